// Private extension module, part 2: the WT901 and CAN codecs of the C core (ss_wt901.h,
// ss_can.h) for snakesense's sources. Registered into snakesense._core by bind_sensors().
//
//   Wt901Parser().feed(data) -> (types uint8 (k,), words int16 (k, 4))
//   wt901_encode(type, words) -> 11 bytes;  wt901_command(reg, value) -> 5 bytes
//   can_pack(kind, node, raw, counter=0, status=0) -> (id, 8 bytes)
//   can_unpack(can_id, data) -> (kind, node, raw, counter, status)
//   can_unpack_many(ids, dlc, data) -> (ok, kind, node, raw, counter, status) arrays
//   can_unpack_witmotion(data) -> (type, (w0, w1, w2))
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

extern "C" {
#include "snakesense/ss_can.h"
#include "snakesense/ss_wt901.h"
}

namespace nb = nanobind;

namespace {

const char *const kKindNames[4] = {"euler", "quaternion", "gyro", "accel"};

// A contiguous byte view of any buffer (bytes, bytearray, memoryview, numpy uint8...), held
// for the call: a bytearray cannot be resized while it is exported.
class ByteView {
  public:
    ByteView(nb::handle object, const char *what) {
        if (PyObject_GetBuffer(object.ptr(), &view_, PyBUF_SIMPLE) != 0) {
            PyErr_Clear();
            throw nb::type_error((std::string(what) + " must be a contiguous bytes-like object (bytes, bytearray, "
                                  "memoryview), got " + nb::inst_name(object).c_str()).c_str());
        }
    }
    ~ByteView() { PyBuffer_Release(&view_); }
    ByteView(const ByteView &) = delete;
    ByteView &operator=(const ByteView &) = delete;
    const uint8_t *data() const { return static_cast<const uint8_t *>(view_.buf); }
    size_t size() const { return static_cast<size_t>(view_.len); }

  private:
    Py_buffer view_{};
};

std::string hex_id(long long id) {
    char text[32];
    if (id < 0) std::snprintf(text, sizeof text, "%lld", id);
    else std::snprintf(text, sizeof text, "0x%03llX", id);
    return text;
}

std::string hex_bytes(const uint8_t *data, size_t size) {
    std::string s;
    char cell[4];
    for (size_t k = 0; k < size; ++k) {
        std::snprintf(cell, sizeof cell, k ? " %02X" : "%02X", data[k]);
        s += cell;
    }
    return s;
}

int16_t checked_int16(long long v, const char *what) {
    if (v < -32768 || v > 32767)
        throw nb::value_error((std::string(what) + " must be -32768..32767, got " + std::to_string(v)).c_str());
    return static_cast<int16_t>(v);
}

uint8_t checked_uint8(long long v, const char *what) {
    if (v < 0 || v > 255)
        throw nb::value_error((std::string(what) + " must be 0..255, got " + std::to_string(v)).c_str());
    return static_cast<uint8_t>(v);
}

// A numpy array over `data` (new[]-allocated), which the array then owns.
template <typename T>
nb::ndarray<nb::numpy, T> owned_array(T *data, std::initializer_list<size_t> shape) {
    nb::capsule owner(data, [](void *p) noexcept { delete[] static_cast<T *>(p); });
    return nb::ndarray<nb::numpy, T>(data, shape, owner);
}

// A new numpy array of `count` (at least one, so that the pointer is never null) elements.
template <typename T>
nb::ndarray<nb::numpy, T> new_array(std::initializer_list<size_t> shape, T **data) {
    size_t count = 1;
    for (size_t d : shape) count *= d;
    *data = new T[count ? count : 1];
    return owned_array<T>(*data, shape);
}

struct Wt901Parser {
    ss_wt901_parser parser;
    Wt901Parser() { ss_wt901_parser_initialise(&parser); }

    nb::tuple feed(nb::handle data) {
        ByteView bytes(data, "feed() data");
        const uint8_t *in = bytes.data();
        const size_t size = bytes.size();
        // Each packet takes 11 bytes of what is held plus what comes in.
        const size_t most = (parser.length + size) / SS_WT901_PACKET_SIZE;
        uint8_t *types;
        int16_t *words;
        auto all_types = new_array<uint8_t>({most}, &types);
        auto all_words = new_array<int16_t>({most, 4}, &words);
        size_t used = 0, count = 0;
        while (used < size) {
            ss_wt901_packet packet;
            int complete = 0;
            const size_t n = ss_wt901_parse(&parser, in + used, size - used, &packet, &complete);
            used += n;
            if (complete && count < most) {
                types[count] = packet.type;
                std::memcpy(words + 4 * count, packet.word, sizeof packet.word);
                ++count;
            } else if (n == 0) {
                break;  // cannot happen with valid arguments; never loop forever
            }
        }
        if (count == most) return nb::make_tuple(all_types, all_words);
        // Fewer packets than the bound: copy into arrays of the exact length.
        uint8_t *t;
        int16_t *w;
        auto out_types = new_array<uint8_t>({count}, &t);
        auto out_words = new_array<int16_t>({count, 4}, &w);
        std::memcpy(t, types, count);
        std::memcpy(w, words, 4 * count * sizeof(int16_t));
        return nb::make_tuple(out_types, out_words);
    }
};

ss_can_kind kind_from_name(const std::string &kind) {
    for (int k = 0; k < 4; ++k)
        if (kind == kKindNames[k]) return static_cast<ss_can_kind>(k);
    throw nb::value_error(("kind must be one of \"euler\", \"quaternion\", \"gyro\", \"accel\", got \"" + kind +
                           "\"").c_str());
}

nb::tuple can_pack(const std::string &kind_name, long long node, const std::vector<long long> &raw,
                   long long counter, long long status) {
    const ss_can_kind kind = kind_from_name(kind_name);
    if (node < 0 || node >= SS_CAN_MAX_NODES)
        throw nb::value_error(("node must be 0.." + std::to_string(SS_CAN_MAX_NODES - 1) + ", got " +
                               std::to_string(node)).c_str());
    const size_t words = kind == SS_CAN_QUATERNION ? 4 : 3;
    if (raw.size() != words)
        throw nb::value_error(("raw must have " + std::to_string(words) + " values for \"" + kind_name + "\", got " +
                               std::to_string(raw.size())).c_str());
    ss_can_message m{};
    m.kind = kind;
    m.node = static_cast<uint8_t>(node);
    for (size_t k = 0; k < words; ++k) m.raw[k] = checked_int16(raw[k], ("raw[" + std::to_string(k) + "]").c_str());
    m.counter = checked_uint8(counter, "counter");
    m.status = checked_uint8(status, "status");
    if (kind == SS_CAN_QUATERNION && (counter != 0 || status != 0))
        throw nb::value_error("quaternion frames carry no counter or status; pass 0");
    ss_can_frame frame{};
    const ss_status st = ss_can_pack(&m, &frame);
    if (st != SS_OK) throw nb::value_error((std::string("can_pack: ") + ss_status_string(st)).c_str());
    return nb::make_tuple(static_cast<unsigned long>(frame.id),
                          nb::bytes(reinterpret_cast<const char *>(frame.data), frame.dlc));
}

nb::tuple raw_tuple(const ss_can_message &m) {
    if (m.kind == SS_CAN_QUATERNION) return nb::make_tuple(m.raw[0], m.raw[1], m.raw[2], m.raw[3]);
    return nb::make_tuple(m.raw[0], m.raw[1], m.raw[2]);
}

nb::tuple can_unpack(long long can_id, nb::handle data) {
    ByteView bytes(data, "data");
    ss_can_frame frame{};
    frame.id = (can_id < 0 || can_id > 0x1FFFFFFF) ? 0xFFFFFFFFu : static_cast<uint32_t>(can_id);
    frame.dlc = static_cast<uint8_t>(bytes.size() > 8 ? 9 : bytes.size());
    std::memcpy(frame.data, bytes.data(), bytes.size() > 8 ? 8 : bytes.size());
    ss_can_message m{};
    const ss_status st = ss_can_unpack(&frame, &m);
    if (st == SS_ERROR_ARGUMENT) throw nb::value_error(("unknown CAN id " + hex_id(can_id)).c_str());
    if (st == SS_ERROR_RANGE)
        throw nb::value_error(("CAN id " + hex_id(can_id) + ": DLC " + std::to_string(bytes.size()) +
                               ", expected 8").c_str());
    if (st != SS_OK) throw nb::value_error((std::string("can_unpack: ") + ss_status_string(st)).c_str());
    return nb::make_tuple(kKindNames[m.kind], m.node, raw_tuple(m), m.counter, m.status);
}

using IdArray = nb::ndarray<const uint32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using DlcArray = nb::ndarray<const uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using DataArray = nb::ndarray<const uint8_t, nb::shape<-1, 8>, nb::c_contig, nb::device::cpu>;

nb::tuple can_unpack_many(IdArray ids, DlcArray dlc, DataArray data) {
    const size_t n = ids.shape(0);
    if (dlc.shape(0) != n || data.shape(0) != n)
        throw nb::value_error(("ids, dlc and data must have the same length; got " + std::to_string(n) + ", " +
                               std::to_string(dlc.shape(0)) + ", " + std::to_string(data.shape(0))).c_str());
    bool *ok;
    int8_t *kind;
    uint8_t *node, *counter, *status;
    int16_t *raw;
    auto a_ok = new_array<bool>({n}, &ok);
    auto a_kind = new_array<int8_t>({n}, &kind);
    auto a_node = new_array<uint8_t>({n}, &node);
    auto a_raw = new_array<int16_t>({n, 4}, &raw);
    auto a_counter = new_array<uint8_t>({n}, &counter);
    auto a_status = new_array<uint8_t>({n}, &status);
    const uint32_t *id = ids.data();
    const uint8_t *len = dlc.data(), *bytes = data.data();
    {
        nb::gil_scoped_release release;  // the inputs are held by this call, the outputs are new
        for (size_t i = 0; i < n; ++i) {
            ss_can_frame frame;
            frame.id = id[i];
            frame.dlc = len[i];
            std::memcpy(frame.data, bytes + 8 * i, 8);
            ss_can_message m;
            const ss_status st = ss_can_unpack(&frame, &m);
            ok[i] = st == SS_OK;
            if (st == SS_OK) {
                kind[i] = static_cast<int8_t>(m.kind);
                node[i] = m.node;
                std::memcpy(raw + 4 * i, m.raw, sizeof m.raw);
                counter[i] = m.counter;
                status[i] = m.status;
            } else {
                // One of ours with a bad DLC keeps its kind and node (so it can be counted as
                // such); anything else is -1.
                const bool ours = frame.id >= SS_CAN_ID_EULER && frame.id < SS_CAN_ID_ACCEL + SS_CAN_MAX_NODES;
                kind[i] = ours ? static_cast<int8_t>((frame.id - SS_CAN_ID_EULER) >> 6) : int8_t(-1);
                node[i] = ours ? static_cast<uint8_t>(frame.id & 0x3Fu) : uint8_t(0);
                std::memset(raw + 4 * i, 0, 4 * sizeof(int16_t));
                counter[i] = 0;
                status[i] = 0;
            }
        }
    }
    return nb::make_tuple(a_ok, a_kind, a_node, a_raw, a_counter, a_status);
}

nb::tuple can_unpack_witmotion(nb::handle data) {
    ByteView bytes(data, "data");
    ss_can_frame frame{};
    frame.dlc = static_cast<uint8_t>(bytes.size() > 8 ? 9 : bytes.size());
    std::memcpy(frame.data, bytes.data(), bytes.size() > 8 ? 8 : bytes.size());
    uint8_t type = 0;
    int16_t word[3] = {0, 0, 0};
    if (ss_can_unpack_witmotion(&frame, &type, word) != SS_OK)
        throw nb::value_error(("not a WitMotion CAN frame (8 bytes: 55, type 51..54, three int16): got " +
                               std::to_string(bytes.size()) + " bytes" +
                               (bytes.size() ? " " + hex_bytes(bytes.data(), bytes.size()) : std::string()))
                                  .c_str());
    return nb::make_tuple(type, nb::make_tuple(word[0], word[1], word[2]));
}

}  // namespace

void bind_sensors(nb::module_ &m) {
    m.attr("STATUS_SENSOR_TIMEOUT") = SS_CAN_STATUS_SENSOR_TIMEOUT;
    m.attr("STATUS_CHECKSUM_ERRORS") = SS_CAN_STATUS_CHECKSUM_ERRORS;
    m.attr("STATUS_RESYNC") = SS_CAN_STATUS_RESYNC;
    m.attr("CAN_KINDS") = nb::make_tuple(kKindNames[0], kKindNames[1], kKindNames[2], kKindNames[3]);

    nb::class_<Wt901Parser>(m, "Wt901Parser", "Streaming WT901 packet parser (ss_wt901_parse); see docs/wt901.md")
        .def(nb::init<>())
        .def("feed", &Wt901Parser::feed, nb::arg("data"),
             "Parse bytes; returns (types uint8 (k,), words int16 (k, 4)) of the k packets completed. "
             "A packet not yet complete is kept for the next call.")
        .def("reset", [](Wt901Parser &p) { ss_wt901_parser_initialise(&p.parser); },
             "Drop any partial packet and zero the counters.")
        .def_prop_ro("packets", [](const Wt901Parser &p) { return p.parser.packets; })
        .def_prop_ro("bytes_skipped", [](const Wt901Parser &p) { return p.parser.bytes_skipped; })
        .def_prop_ro("checksum_errors", [](const Wt901Parser &p) { return p.parser.checksum_errors; })
        .def_prop_ro("unknown_types", [](const Wt901Parser &p) { return p.parser.unknown_types; });

    m.def(
        "wt901_encode",
        [](long long type, const std::vector<long long> &words) {
            const uint8_t t = checked_uint8(type, "type");
            if (words.size() != 4)
                throw nb::value_error(("words must have 4 values, got " + std::to_string(words.size())).c_str());
            int16_t w[4];
            for (int k = 0; k < 4; ++k) w[k] = checked_int16(words[k], ("words[" + std::to_string(k) + "]").c_str());
            uint8_t out[SS_WT901_PACKET_SIZE];
            ss_wt901_encode(t, w, out);
            return nb::bytes(reinterpret_cast<const char *>(out), sizeof out);
        },
        nb::arg("type"), nb::arg("words"), "One 11-byte WT901 packet 55 TYPE w0..w3 (int16 LE) SUM.");
    m.def(
        "wt901_command",
        [](long long reg, long long value) {
            const uint8_t r = checked_uint8(reg, "reg");
            if (value < -32768 || value > 65535)
                throw nb::value_error(("value must be -32768..65535, got " + std::to_string(value)).c_str());
            uint8_t out[5];
            ss_wt901_command(r, static_cast<uint16_t>(value & 0xFFFF), out);
            return nb::bytes(reinterpret_cast<const char *>(out), sizeof out);
        },
        nb::arg("reg"), nb::arg("value"),
        "The 5-byte command FF AA reg lo hi writing value (0..65535, or an int16 as two's complement).");
    m.def("can_pack", &can_pack, nb::arg("kind"), nb::arg("node"), nb::arg("raw"), nb::arg("counter") = 0,
          nb::arg("status") = 0, "(id, 8 data bytes) of a snakesense CAN frame (docs/can.md).");
    m.def("can_unpack", &can_unpack, nb::arg("can_id"), nb::arg("data"),
          "(kind, node, raw words, counter, status) of a snakesense CAN frame; ValueError if it is not one.");
    m.def("can_unpack_many", &can_unpack_many, nb::arg("ids"), nb::arg("dlc"), nb::arg("data"),
          "Decode N frames at once: (ok, kind [-1 not ours], node, raw (N, 4), counter, status). A frame with one "
          "of our ids but a DLC other than 8 has ok False and keeps its kind and node.");
    m.def("can_unpack_witmotion", &can_unpack_witmotion, nb::arg("data"),
          "(type, (w0, w1, w2)) of a WitMotion CAN sensor frame 55 TYPE + three int16 LE.");
}
