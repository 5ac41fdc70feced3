// CSV text in and out for snakesense.io.csv (ANGLES.csv, SHAPE.csv; docs/formats.md). Registered
// into snakesense._core by bind_csv().
//
//   format_rows(table, decimals, trim_first, threads=1) -> bytes
//       rows of a (rows, columns) float64 table, every value fixed with `decimals` decimals, correctly
//       rounded (as printf's %.*f), "-0.000000" written as "0.000000"; `trim_first`: the first column
//       drops trailing zero decimals (keeping one). Threads split the rows; the text is the same.
//   CsvFormatter().format(table, decimals, trim_first, threads=1) -> [memoryview, ...]
//   CsvFormatter().format_columns([column, ...], decimals, trim_first, threads=1) -> [memoryview, ...]
//       (columns: float64 1-D arrays of equal length, any stride: views of a Shape's buffer)
//       the same text in parts (one per thread) in buffers the formatter keeps and reuses: valid
//       until its next call (for a writer that writes them out at once).
//   parse_rows(data, start, final, cells, slots, values, lines, row, line) -> (rows, start, line, error)
//       plain CSV rows (no quotes; line ends \n, \r\n or \r; blank lines skipped) from data[start:]
//       into values[row:] (float64 (R, k)) and lines[row:] (int64 (R,), each row's 1-based line):
//       slots[c] is the column of values that cell c goes to, or -1 (ignored). Stops when values
//       is full or at a line not yet complete (unless `final`: the data is the file's end).
//       Returns the rows added, where to go on in data, the next line's number and None, or at the
//       first bad row or cell (in file order, cells left to right) error = (line, problem, cell,
//       cell count, cell bytes): problem "short" / "long" (a row with fewer / more cells than
//       `cells`), "empty", "number" (not a number), "finite" (not a finite number).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

namespace nb = nanobind;

namespace {

constexpr int kFastDecimals = 15;  // formatting: more decimals take the slow path
// 10^k, exact in a double for k <= 22
const double kPow10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                           1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
// |v| below this: |v| * 10^d < 2^50, so that the rounding trick and the integer digits are exact
const double kFastLimit[kFastDecimals + 1] = {1e15, 1e14, 1e13, 1e12, 1e11, 1e10, 1e9, 1e8,
                                             1e7,  1e6,  1e5,  1e4,  1e3,  1e2,  1e1, 1e0};
const uint64_t kPow10Int[kFastDecimals + 1] = {1ull,
                                               10ull,
                                               100ull,
                                               1000ull,
                                               10000ull,
                                               100000ull,
                                               1000000ull,
                                               10000000ull,
                                               100000000ull,
                                               1000000000ull,
                                               10000000000ull,
                                               100000000000ull,
                                               1000000000000ull,
                                               10000000000000ull,
                                               100000000000000ull,
                                               1000000000000000ull};

const char kDigitPairs[201] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839404142434445464748495051525354"
    "5556575859606162636465666768697071727374757677787980818283848586878889909192939495969798"
    "99";

// The decimal digits of u < 10^width, exactly `width` of them (leading zeros), ending at `end`.
inline void fixed_digits(char *end, uint64_t u, int width) {
    char *p = end;
    for (; width >= 2; width -= 2) {
        const unsigned pair = (unsigned)(u % 100);
        u /= 100;
        p -= 2;
        std::memcpy(p, kDigitPairs + 2 * pair, 2);
    }
    if (width) *--p = (char)('0' + u);
}

// How many decimal digits u has (1 for 0).
inline int digit_count(uint64_t u) {
    int n = 1;
    for (; u >= 10000; u /= 10000) n += 4;
    return n + (u >= 10) + (u >= 100) + (u >= 1000);
}

// a * b = p + err exactly (Dekker's product with Veltkamp's split; no fma instruction needed)
inline void two_product(double a, double b, double &p, double &err) {
    const double split = 134217729.0;  // 2^27 + 1
    p = a * b;
    double t = split * a, ah = t - (t - a), al = a - ah;
    t = split * b;
    double bh = t - (t - b), bl = b - bh;
    err = ((ah * bh - p) + ah * bl + al * bh) + al * bl;
}

// One value as printf's "%.*f" would write it (correctly rounded), except that a value printing as
// -0.000... is written without its sign; `trim`: trailing zero decimals dropped, one kept. Writes
// at cell (room for 400 chars) and returns the end. D: the decimals, fixed at compile time (0..9,
// the divisions by 10^D become multiplications) or -1 (given at run time in `decimals`).
template <int D>
char *format_value(char *cell, double v, int decimals, bool trim) {
    if (D >= 0) decimals = D;
    char *last = nullptr;
    // The fast path: r = v * 10^d rounded to an integer is the correctly rounded value whenever the
    // exact v * 10^d - r is below 1/2 in magnitude (no tie, no off-by-one product). That difference
    // is (p - r) + err with p + err = v * 10^d exactly, p - r exact (Sterbenz), rounded once: a
    // rounded value below 1/2 means an exact one below 1/2.
    if (decimals <= kFastDecimals && std::fabs(v) < kFastLimit[decimals]) {  // also false for NaN
        double p, err;
        two_product(v, kPow10[decimals], p, err);
        const double magic = 6755399441055744.0;  // 1.5 * 2^52: rounds |p| < 2^51 to an integer, ties to even
        const double r = (p + magic) - magic;
        const double residual = (p - r) + err;
        if (std::fabs(residual) < 0.5) {
            const uint64_t u = (uint64_t)std::fabs(r);
            const uint64_t scale = D >= 0 ? kPow10Int[D < 0 ? 0 : D] : kPow10Int[decimals];
            const uint64_t whole = u / scale, frac = u - whole * scale;
            char *q = cell;
            if (r != 0.0 && v < 0) *q++ = '-';
            const int width = digit_count(whole);
            q += width;
            fixed_digits(q, whole, width);
            if (decimals > 0) {
                *q = '.';
                q += 1 + decimals;
                fixed_digits(q, frac, decimals);
            }
            last = q;
        }
    }
    if (last == nullptr) {  // ties, huge values, NaN and infinities: std::to_chars
        auto res = std::to_chars(cell, cell + 400, v, std::chars_format::fixed, decimals);
        last = res.ptr;
        if (res.ec != std::errc()) last = cell + std::snprintf(cell, 400, "%.*f", decimals, v);
        if (*cell == '-' && std::all_of(cell + 1, last, [](char ch) { return ch == '0' || ch == '.'; })) {
            std::memmove(cell, cell + 1, (size_t)(last - cell - 1));  // no negative zero
            --last;
        }
    }
    if (trim && decimals > 1) {
        char *dot = std::find(cell, last, '.');
        if (dot != last)
            while (last > dot + 2 && last[-1] == '0') --last;
    }
    return last;
}

// Row r of the columns (column c's value of row r: column[c][r * stride[c]]) as CSV text at p (room
// for a row of 400-char cells); returns the end.
template <int D>
char *format_row(char *p, const double *const *column, const ptrdiff_t *stride, size_t r, size_t cols, int decimals,
                 bool trim_first) {
    for (size_t c = 0; c < cols; ++c) {
        p = format_value<D>(p, column[c][(ptrdiff_t)r * stride[c]], decimals, c == 0 && trim_first);
        *p++ = ',';
    }
    if (cols) p[-1] = '\n';
    return p;
}

using RowFormat = char *(*)(char *, const double *const *, const ptrdiff_t *, size_t, size_t, int, bool);

RowFormat row_format(int decimals) {
    switch (decimals) {
        case 0: return format_row<0>;
        case 1: return format_row<1>;
        case 2: return format_row<2>;
        case 3: return format_row<3>;
        case 4: return format_row<4>;
        case 5: return format_row<5>;
        case 6: return format_row<6>;
        case 7: return format_row<7>;
        case 8: return format_row<8>;
        case 9: return format_row<9>;
        default: return format_row<-1>;
    }
}

// Formats tables into buffers of its own, one per thread, kept from call to call (no allocation and
// no page faults once they have grown to a chunk's text).
class Formatter {
  public:
    // The rows of the table as text in `workers` consecutive parts (parts()[w], used_[w] bytes).
    // The rows of a C-contiguous (rows, cols) table.
    void format(const double *v, size_t rows, size_t cols, int decimals, bool trim_first, int threads) {
        std::vector<const double *> column(cols);
        std::vector<ptrdiff_t> stride(cols, (ptrdiff_t)cols);
        for (size_t c = 0; c < cols; ++c) column[c] = v + c;
        format(column, stride, rows, decimals, trim_first, threads);
    }

    // The rows of columns given one by one: row r of column c is column[c][r * stride[c]].
    void format(const std::vector<const double *> &column, const std::vector<ptrdiff_t> &stride, size_t rows,
                int decimals, bool trim_first, int threads) {
        const size_t cols = column.size();
        if (decimals < 0 || decimals > 17) throw nb::value_error("decimals must be 0..17");
        size_t workers = threads <= 0 ? std::max(1u, std::thread::hardware_concurrency()) : (size_t)threads;
        workers = std::max<size_t>(1, std::min(workers, rows / 256));  // threads only for large tables
        if (buffers_.size() < workers) buffers_.resize(workers);
        used_.assign(workers, 0);
        const RowFormat format = row_format(decimals);
        nb::gil_scoped_release release;
        auto work = [&](size_t w) {
            size_t r0 = rows * w / workers, r1 = rows * (w + 1) / workers;
            std::vector<char> &buffer = buffers_[w];
            const size_t row_max = cols * kCellMax;  // a row can never be longer than this
            char *p = buffer.data(), *limit = p + buffer.size();
            for (size_t r = r0; r < r1; ++r) {
                if ((size_t)(limit - p) < row_max) {  // grow: to the estimate for the rest, or double
                    size_t at = (size_t)(p - buffer.data());
                    size_t want = std::max(at + row_max + (r1 - r) * cols * (size_t)(decimals + 8), 2 * buffer.size());
                    buffer.resize(want);
                    p = buffer.data() + at;
                    limit = buffer.data() + buffer.size();
                }
                p = format(p, column.data(), stride.data(), r, cols, decimals, trim_first);
            }
            used_[w] = (size_t)(p - buffer.data());
        };
        if (workers == 1) {
            work(0);
        } else {
            std::vector<std::thread> pool;
            for (size_t w = 1; w < workers; ++w) pool.emplace_back(work, w);
            work(0);
            for (auto &t : pool) t.join();
        }
    }
    size_t size() const {
        size_t total = 0;
        for (size_t u : used_) total += u;
        return total;
    }
    void copy_to(char *dst) const {
        for (size_t w = 0; w < used_.size(); ++w) {
            std::memcpy(dst, buffers_[w].data(), used_[w]);
            dst += used_[w];
        }
    }
    // The parts as read-only memoryviews of the buffers, valid until the next format().
    nb::list views() {
        nb::list out;
        for (size_t w = 0; w < used_.size(); ++w)
            out.append(nb::steal(PyMemoryView_FromMemory(buffers_[w].data(), (Py_ssize_t)used_[w], PyBUF_READ)));
        return out;
    }

  private:
    static constexpr size_t kCellMax = 400;  // format_value's longest cell, with its comma
    std::vector<std::vector<char>> buffers_;
    std::vector<size_t> used_;
};

using Table = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Column = nb::ndarray<const double, nb::ndim<1>, nb::device::cpu>;  // any stride

nb::bytes format_rows(Table table, int decimals, bool trim_first, int threads) {
    Formatter f;
    f.format(table.data(), table.shape(0), table.shape(1), decimals, trim_first, threads);
    PyObject *out = PyBytes_FromStringAndSize(nullptr, (Py_ssize_t)f.size());
    if (!out) throw nb::python_error();
    f.copy_to(PyBytes_AS_STRING(out));
    return nb::steal<nb::bytes>(out);
}

// ---- parsing ----

inline bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\v' || c == '\f'; }

enum Problem { kNone, kShort, kLong, kEmpty, kNumber, kFinite };
const char *const kProblemNames[] = {"", "short", "long", "empty", "number", "finite"};

// A cell's number (spaces around it allowed, a leading + too), or why it is not a finite one.
Problem parse_number(const char *b, const char *e, double &value) {
    while (b < e && is_blank(*b)) ++b;
    while (e > b && is_blank(e[-1])) --e;
    if (b == e) return kEmpty;
    // The fast path (Clinger's): plain decimals with at most 2^53 as their digits and at most 22
    // after the point are w / 10^k, both exact, one correctly rounded division.
    {
        const char *s = b;
        const bool negative = *s == '-';
        s += negative || *s == '+';
        uint64_t w = 0;
        int digits = 0, after = -1;
        for (; s < e; ++s) {
            const unsigned d = (unsigned)(*s - '0');
            if (d < 10) {
                w = w * 10 + d;
                if (++digits > 18) break;
                after += after >= 0;
            } else if (*s == '.' && after < 0) {
                after = 0;
            } else {
                break;
            }
        }
        if (s == e && digits > 0 && w <= (1ull << 53) && after <= 22) {
            value = after > 0 ? (double)w / kPow10[after] : (double)w;
            if (negative) value = -value;
            return kNone;
        }
    }
    const char *s = b;
    if (*s == '+') {
        ++s;
        if (s == e || *s == '-' || *s == '+') return kNumber;
    }
    auto res = std::from_chars(s, e, value, std::chars_format::general);
    if (res.ptr != e) return kNumber;
    if (res.ec == std::errc::result_out_of_range) {  // overflow (not finite) or underflow (0 or subnormal)
        std::string copy(s, e);
        value = std::strtod(copy.c_str(), nullptr);
    } else if (res.ec != std::errc()) {
        return kNumber;
    }
    if (!std::isfinite(value)) return kFinite;
    return kNone;
}

struct Buffer {
    explicit Buffer(nb::handle obj) {
        if (PyObject_GetBuffer(obj.ptr(), &view, PyBUF_SIMPLE) != 0) {
            PyErr_Clear();
            throw nb::type_error("expected bytes");
        }
    }
    ~Buffer() { PyBuffer_Release(&view); }
    Buffer(const Buffer &) = delete;
    Buffer &operator=(const Buffer &) = delete;
    Py_buffer view{};
};

nb::tuple parse_rows(nb::handle data, size_t start, bool final, size_t cells, const std::vector<int> &slots,
                     nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu> values,
                     nb::ndarray<int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu> lines, size_t row, long line) {
    Buffer buffer(data);
    const char *const text = static_cast<const char *>(buffer.view.buf);
    const size_t size = (size_t)buffer.view.len;
    const size_t capacity = values.shape(0), width = values.shape(1);
    if (lines.shape(0) != capacity) throw nb::value_error("values and lines must have the same rows");
    if (slots.size() != cells) throw nb::value_error("slots must have one entry per cell");
    for (int s : slots)
        if (s >= (int)width) throw nb::value_error("a slot is beyond the columns of values");
    if (start > size) throw nb::value_error("start is beyond the data");
    double *out = values.data();
    int64_t *out_lines = lines.data();
    const size_t first_row = row;
    Problem problem = kNone;
    size_t bad_cell = 0, cell_count = 0;
    const char *bad_begin = nullptr, *bad_end = nullptr;
    long bad_line = 0;
    {
        nb::gil_scoped_release release;
        const char *p = text + start, *const end = text + size;
        while (row < capacity && p < end) {
            // the line [p, eol) and where the next begins
            const char *eol = p;
            while (eol < end && *eol != '\n' && *eol != '\r') ++eol;
            const char *next;
            if (eol == end) {
                if (!final) break;  // not complete yet
                next = end;
            } else if (*eol == '\r') {
                if (eol + 1 == end && !final) break;  // \r\n split over two reads?
                next = eol + 1 < end && eol[1] == '\n' ? eol + 2 : eol + 1;
            } else {
                next = eol + 1;
            }
            const char *q = p;
            while (q < eol && is_blank(*q)) ++q;
            if (q == eol) {  // a blank line: skipped, counted
                p = next;
                ++line;
                continue;
            }
            double *dst = out + row * width;
            size_t c = 0;
            const char *b = p;
            while (true) {
                const char *e = b;
                while (e < eol && *e != ',') ++e;
                if (c < cells && slots[c] >= 0 && problem == kNone) {
                    Problem pr = parse_number(b, e, dst[slots[c]]);
                    if (pr != kNone) {
                        problem = pr;
                        bad_cell = c;
                        bad_begin = b;
                        bad_end = e;
                    }
                }
                ++c;
                if (e == eol) break;
                b = e + 1;
            }
            if (c != cells) {  // the row's length is reported before its cells
                problem = c < cells ? kShort : kLong;
                bad_cell = c;
                bad_begin = bad_end = nullptr;
            }
            if (problem != kNone) {
                cell_count = c;
                bad_line = line;
                break;
            }
            out_lines[row] = line;
            ++row;
            ++line;
            p = next;
        }
        start = (size_t)(p - text);
    }
    if (problem != kNone) {
        nb::object cell = bad_begin ? nb::bytes(bad_begin, (size_t)(bad_end - bad_begin)) : nb::bytes("", 0);
        return nb::make_tuple(row - first_row, start, line,
                              nb::make_tuple(bad_line, kProblemNames[problem], bad_cell, cell_count, cell));
    }
    return nb::make_tuple(row - first_row, start, line, nb::none());
}

}  // namespace

void bind_csv(nb::module_ &m) {
    nb::class_<Formatter>(m, "CsvFormatter")
        .def(nb::init<>())
        .def("format",
             [](Formatter &f, Table table, int decimals, bool trim_first, int threads) {
                 f.format(table.data(), table.shape(0), table.shape(1), decimals, trim_first, threads);
                 return f.views();
             },
             nb::arg("table"), nb::arg("decimals"), nb::arg("trim_first"), nb::arg("threads") = 1)
        .def("format_columns",
             [](Formatter &f, const std::vector<Column> &columns, int decimals, bool trim_first, int threads) {
                 std::vector<const double *> column;
                 std::vector<ptrdiff_t> stride;
                 const size_t rows = columns.empty() ? 0 : columns[0].shape(0);
                 for (const Column &c : columns) {
                     if (c.shape(0) != rows) throw nb::value_error("the columns must have the same length");
                     column.push_back(c.data());
                     stride.push_back((ptrdiff_t)c.stride(0));
                 }
                 f.format(column, stride, rows, decimals, trim_first, threads);
                 return f.views();
             },
             nb::arg("columns"), nb::arg("decimals"), nb::arg("trim_first"), nb::arg("threads") = 1);
    m.def("format_rows", &format_rows, nb::arg("table"), nb::arg("decimals"), nb::arg("trim_first"),
          nb::arg("threads") = 1);
    m.def("parse_rows", &parse_rows, nb::arg("data"), nb::arg("start"), nb::arg("final"), nb::arg("cells"),
          nb::arg("slots"), nb::arg("values"), nb::arg("lines"), nb::arg("row"), nb::arg("line"));
}
