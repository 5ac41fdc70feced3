// Private extension module: the C core behind numpy arrays. Use snakesense.Robot instead.
//
// Every call writes into one caller-owned float64 buffer holding, for T frames, the
// sections [joint_deg T*n*2][twist_deg T*n][xyz_mm T*(n+1)*3][matrix T*(n+1)*9]
// [rpy_deg T*(n+1)*3] (bodies are P1..Pn then G). snakesense.Shape makes the views.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

extern "C" {
#include "snakesense/snakesense.h"
}

namespace nb = nanobind;

namespace {

// The input of every call: a C-contiguous float64 array, taken through the buffer protocol.
// nb::ndarray imports numpy arrays through DLPack, a capsule per call, which was a third of a
// 20-module frame from Python (measured with perf); a buffer view costs a fraction of that.
// Anything else raises TypeError, and snakesense.Robot converts it with numpy and calls again.
class InArray {
  public:
    explicit InArray(nb::handle obj) {
        if (PyObject_GetBuffer(obj.ptr(), &view_, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
            PyErr_Clear();
            throw nb::type_error("expected a C-contiguous float64 array");
        }
        const char *f = view_.format ? view_.format : "B";
        if (*f == '@' || *f == '=' || *f == '<') ++f;  // native / little-endian (x86, Arm)
        if (view_.itemsize != 8 || f[0] != 'd' || f[1] != '\0') {
            PyBuffer_Release(&view_);
            throw nb::type_error("expected a C-contiguous float64 array");
        }
    }
    ~InArray() { PyBuffer_Release(&view_); }
    InArray(const InArray &) = delete;
    InArray &operator=(const InArray &) = delete;
    size_t ndim() const { return (size_t)view_.ndim; }
    size_t shape(size_t k) const { return (size_t)view_.shape[k]; }
    size_t size() const { return (size_t)view_.len / sizeof(double); }
    const double *data() const { return static_cast<const double *>(view_.buf); }

  private:
    Py_buffer view_{};
};

enum class Input { euler, quaternion, matrix, joints };

const char *input_name(Input kind) {
    switch (kind) {
    case Input::euler: return "euler_deg";
    case Input::quaternion: return "wxyz";
    case Input::matrix: return "world_from_platform";
    case Input::joints: return "joint_deg";
    }
    return "input";
}

std::string shape_string(const std::vector<size_t> &dims) {
    std::string s = "(";
    for (size_t i = 0; i < dims.size(); ++i) {
        if (i) s += ", ";
        s += std::to_string(dims[i]);
    }
    if (dims.size() == 1) s += ",";
    return s + ")";
}

// Result storage for T frames (see the layout at the top), owned here so that a call
// takes it by reference instead of importing an ndarray each frame.
struct ShapeBuffer {
    size_t modules, frames;  // frames == 0 with single == true means one frame without a T axis
    bool single;
    std::vector<double> data;
    ShapeBuffer(size_t modules_, long frames_)
        : modules(modules_), frames(frames_ < 0 ? 1 : (size_t)frames_), single(frames_ < 0),
          data(frames * (3 * modules + 15 * (modules + 1))) {}
    // ValueError unless this buffer is robot.empty_shape(...) for `frames` frames of a `modules` robot
    void check(size_t modules_, size_t frames_, bool single_) const {
        if (modules != modules_)
            throw nb::value_error(("out was made for a robot with " + std::to_string(modules) +
                                   " modules; this robot has " + std::to_string(modules_)).c_str());
        if (frames != frames_ || single != single_)
            throw nb::value_error(("out must be robot.empty_shape(" + (single_ ? std::string() : std::to_string(frames_)) +
                                   ") for this input").c_str());
    }
};

struct Kinematics {
    ss_robot robot{};

    Kinematics(int modules, const std::string &joint_order, const std::vector<double> &d1_mm,
               const std::vector<double> &d2_mm, std::array<double, 3> tool_xyz_mm,
               std::array<double, 3> tool_rpy_deg) {
        if (modules < 1 || modules > SS_MAX_MODULES)
            throw nb::value_error(("modules must be 1.." + std::to_string(SS_MAX_MODULES) + ", got " +
                                   std::to_string(modules)).c_str());
        ss_robot_settings s = ss_robot_settings_default;
        s.modules = modules;
        if (joint_order == "yx") s.joint_order = SS_JOINT_ORDER_YX;
        else if (joint_order == "xy") s.joint_order = SS_JOINT_ORDER_XY;
        else throw nb::value_error(("joint_order must be \"yx\" or \"xy\", got \"" + joint_order + "\"").c_str());
        if (d1_mm.size() != (size_t)modules || d2_mm.size() != (size_t)modules)
            throw nb::value_error("d1_mm and d2_mm must have one length per module");
        for (int k = 0; k < 3; ++k) {
            s.tool_xyz_mm[k] = tool_xyz_mm[k];
            s.tool_rpy_deg[k] = tool_rpy_deg[k];
        }
        ss_status st = ss_robot_initialise(&robot, &s);
        if (st != SS_OK) throw nb::value_error((std::string("robot: ") + ss_status_string(st)).c_str());
        for (int j = 0; j < modules; ++j) {
            st = ss_robot_set_module(&robot, j + 1, d1_mm[j], d2_mm[j]);
            if (st != SS_OK)
                throw nb::value_error(("module " + std::to_string(j + 1) + ": d1_mm/d2_mm " +
                                       ss_status_string(st)).c_str());
        }
    }

    size_t n() const { return (size_t)robot.modules; }
    size_t record_size() const { return 3 * n() + 15 * (n() + 1); }

    // Trailing dimensions one frame of this input must have (no heap: this runs every frame).
    struct Dims {
        size_t ndim, d[3];
    };
    Dims frame_dims(Input kind) const {
        switch (kind) {
        case Input::euler: return {2, {n() + 1, 3, 0}};
        case Input::quaternion: return {2, {n() + 1, 4, 0}};
        case Input::matrix: return {3, {n() + 1, 3, 3}};
        case Input::joints: return {2, {n(), 2, 0}};
        }
        return {0, {0, 0, 0}};
    }

    // Number of frames in `in` (1 for a single frame), or a ValueError naming the expected shape.
    size_t frames_of(Input kind, const InArray &in) const {
        const Dims want = frame_dims(kind);
        const size_t nd = in.ndim();
        bool ok = nd == want.ndim || nd == want.ndim + 1;
        for (size_t k = 0; ok && k < want.ndim; ++k) ok = in.shape(nd - want.ndim + k) == want.d[k];
        if (!ok) {
            std::vector<size_t> got, w(want.d, want.d + want.ndim);
            for (size_t k = 0; k < nd; ++k) got.push_back(in.shape(k));
            const std::string wants = shape_string(w), wantb = "(T, " + wants.substr(1);
            throw nb::value_error((std::string(input_name(kind)) + " must have shape " + wants + " or " + wantb +
                                   " for a robot with " + std::to_string(n()) + " modules; got " +
                                   shape_string(got)).c_str());
        }
        return nd == want.ndim ? 1 : in.shape(0);
    }

    [[noreturn]] void raise_bad_frame(Input kind, const InArray &in, size_t frame, ss_status st, bool batch) const {
        const Dims dims = frame_dims(kind);
        size_t width = 1;
        for (size_t k = 1; k < dims.ndim; ++k) width *= dims.d[k];
        const size_t items = dims.d[0];
        const double *f = in.data() + frame * items * width;
        std::string where = std::string(input_name(kind)) + "[" + (batch ? std::to_string(frame) + ", " : "");
        for (size_t i = 0; i < items; ++i) {
            const double *v = f + i * width;
            double norm2 = 0;
            bool finite = true;
            for (size_t k = 0; k < width; ++k) {
                finite = finite && std::isfinite(v[k]);
                norm2 += v[k] * v[k];
            }
            const std::string item = (kind == Input::joints ? "joint " + std::to_string(i + 1)
                                                            : "sensor " + std::to_string(i));
            if (!finite)
                throw nb::value_error((where + std::to_string(i) + "] (" + item + ") is not finite").c_str());
            if (kind == Input::quaternion && std::fabs(std::sqrt(norm2) - 1.0) > SS_QUATERNION_NORM_TOLERANCE) {
                char buf[64];
                std::snprintf(buf, sizeof buf, "%.6g", std::sqrt(norm2));
                throw nb::value_error((where + std::to_string(i) + "] (" + item + ") has norm " + buf +
                                       "; a unit quaternion {w, x, y, z} is expected").c_str());
            }
        }
        throw nb::value_error((std::string(input_name(kind)) + ": " + ss_status_string(st)).c_str());
    }

    void run(Input kind, const InArray &in, ShapeBuffer &out, int threads) const {
        const size_t frames = frames_of(kind, in);
        const bool single = in.ndim() == frame_dims(kind).ndim;
        out.check(n(), frames, single);
        if (frames == 0) return;
        const size_t n = this->n(), b = n + 1;
        double *base = out.data.data();
        // Section starts for all frames, and the per-frame step of each section.
        double *joint = base, *twist = joint + frames * 2 * n, *xyz = twist + frames * n;
        double *matrix = xyz + frames * 3 * b, *rpy = matrix + frames * 9 * b;
        const size_t in_step = frames == 0 ? 0 : in.size() / frames;
        auto chunk = [&](size_t first, size_t count, size_t *failed) -> ss_status {
            ss_shape s{joint + first * 2 * n, twist + first * n, xyz + first * 3 * b, matrix + first * 9 * b,
                       rpy + first * 3 * b};
            const double *src = in.data() + first * in_step;
            ss_status st = SS_OK;
            switch (kind) {
            case Input::euler: st = ss_shape_from_euler_batch(&robot, count, src, &s, failed); break;
            case Input::quaternion: st = ss_shape_from_quaternion_batch(&robot, count, src, &s, failed); break;
            case Input::joints: st = ss_forward_batch(&robot, count, src, &s, failed); break;
            case Input::matrix: st = ss_shape_from_matrix_batch(&robot, count, src, &s, failed); break;
            }
            *failed += first;
            return st;
        };
        ss_status st = SS_OK;
        size_t failed = 0;
        if (frames == 1) {
            st = chunk(0, 1, &failed);  // the 100 Hz path: no threads, no GIL dance
        } else {
            size_t workers = threads <= 0 ? std::max(1u, std::thread::hardware_concurrency()) : (size_t)threads;
            workers = std::min(workers, std::max<size_t>(1, frames / 256));
            nb::gil_scoped_release release;
            std::vector<ss_status> sts(workers, SS_OK);
            std::vector<size_t> fails(workers, frames);
            std::vector<std::thread> pool;
            const size_t per = (frames + workers - 1) / workers;
            for (size_t w = 1; w < workers; ++w) {
                const size_t first = std::min(frames, w * per), count = std::min(per, frames - first);
                pool.emplace_back([&, w, first, count] { sts[w] = chunk(first, count, &fails[w]); });
            }
            sts[0] = chunk(0, std::min(per, frames), &fails[0]);
            for (auto &t : pool) t.join();
            for (size_t w = 0; w < workers; ++w) {
                if (sts[w] != SS_OK) {  // first failing chunk holds the earliest bad frame
                    st = sts[w];
                    failed = fails[w];
                    break;
                }
            }
        }
        if (st != SS_OK) raise_bad_frame(kind, in, failed, st, !single);
    }
};

// ---- the chain estimator (core/include/snakesense/ss_chain.h, docs/estimators.md) ----

// Per-frame health of T frames (or one frame without the T axis), owned here so that an
// estimate fills it in place; the properties are numpy views.
struct ChainHealthBuffer {
    size_t modules, frames;
    bool single;
    std::vector<int32_t> iterations, at_limit_count;
    std::vector<uint8_t> converged, distrusted, dropped, unobservable;
    std::vector<double> cost, heading_residual_deg, tilt_residual_deg, tilt_sigma_deg, heading_sigma_deg,
        normal_elevation_deg, world_from_p0;
    ChainHealthBuffer(size_t modules_, long frames_)
        : modules(modules_), frames(frames_ < 0 ? 1 : (size_t)frames_), single(frames_ < 0), iterations(frames),
          at_limit_count(frames), converged(frames), distrusted(frames * (modules + 1)), dropped(frames * (modules + 1)),
          unobservable(frames * modules),
          cost(frames), heading_residual_deg(frames * (modules + 1)), tilt_residual_deg(frames * (modules + 1)),
          tilt_sigma_deg(frames * (modules + 1)), heading_sigma_deg(frames * (modules + 1)),
          normal_elevation_deg(frames * modules), world_from_p0(frames * 9) {}

    void store(size_t f, const ss_chain_health &h) {
        const size_t n = modules, b = n + 1;
        iterations[f] = h.iterations;
        at_limit_count[f] = h.at_limit_count;
        converged[f] = (uint8_t)h.converged;
        cost[f] = h.cost;
        std::copy(h.distrusted, h.distrusted + b, distrusted.begin() + f * b);
        std::copy(h.dropped, h.dropped + b, dropped.begin() + f * b);
        std::copy(h.unobservable, h.unobservable + n, unobservable.begin() + f * n);
        std::copy(h.heading_residual_deg, h.heading_residual_deg + b, heading_residual_deg.begin() + f * b);
        std::copy(h.tilt_residual_deg, h.tilt_residual_deg + b, tilt_residual_deg.begin() + f * b);
        std::copy(h.tilt_sigma_deg, h.tilt_sigma_deg + b, tilt_sigma_deg.begin() + f * b);
        std::copy(h.heading_sigma_deg, h.heading_sigma_deg + b, heading_sigma_deg.begin() + f * b);
        std::copy(h.normal_elevation_deg, h.normal_elevation_deg + n, normal_elevation_deg.begin() + f * n);
        std::copy(h.world_from_p0, h.world_from_p0 + 9, world_from_p0.begin() + f * 9);
    }

    // Shape of a per-frame array with trailing dimensions `tail`.
    std::vector<size_t> dims(std::initializer_list<size_t> tail) const {
        std::vector<size_t> d;
        if (!single) d.push_back(frames);
        d.insert(d.end(), tail);
        return d;
    }
};

template <typename T>
nb::object health_view(nb::handle self, std::vector<T> &data, const std::vector<size_t> &shape) {
    using View = std::conditional_t<std::is_same_v<T, uint8_t>, bool, T>;
    return nb::cast(nb::ndarray<nb::numpy, View>((View *)data.data(), shape.size(), shape.data(), self),
                    nb::rv_policy::reference_internal, self);
}

struct ChainEstimator {
    Kinematics kin;  // a copy: the estimator keeps its own robot (lengths, order, mountings)
    ss_chain chain{};
    ss_chain_health scratch{};

    ChainEstimator(const Kinematics &k, double tilt_accuracy_deg, double heading_accuracy_deg,
                   const std::string &heading, const std::string &loss, double robust_threshold,
                   double joint_limit_deg, int max_iterations, double step_tolerance_deg,
                   double unobservable_elevation_deg, double skew_frames)
        : kin(k) {
        ss_chain_settings s = ss_chain_settings_default;
        s.tilt_accuracy_deg = tilt_accuracy_deg;
        s.heading_accuracy_deg = heading_accuracy_deg;
        if (heading == "all") s.heading = SS_CHAIN_HEADING_ALL;
        else if (heading == "base") s.heading = SS_CHAIN_HEADING_BASE;
        else if (heading == "none") s.heading = SS_CHAIN_HEADING_NONE;
        else throw nb::value_error(("heading must be \"all\", \"base\" or \"none\", got \"" + heading + "\"").c_str());
        if (loss == "cauchy") s.loss = SS_CHAIN_LOSS_CAUCHY;
        else if (loss == "huber") s.loss = SS_CHAIN_LOSS_HUBER;
        else throw nb::value_error(("loss must be \"cauchy\" or \"huber\", got \"" + loss + "\"").c_str());
        s.robust_threshold = robust_threshold;
        s.joint_limit_deg = joint_limit_deg;
        s.max_iterations = max_iterations;
        s.step_tolerance_deg = step_tolerance_deg;
        s.unobservable_elevation_deg = unobservable_elevation_deg;
        s.skew_frames = skew_frames;
        const ss_status st = ss_chain_initialise(&chain, &kin.robot, &s);
        if (st != SS_OK)
            throw nb::value_error((std::string("chain estimator settings: ") + ss_status_string(st) +
                                   " (accuracies, robust_threshold and step_tolerance_deg > 0, joint_limit_deg >= 0, "
                                   "max_iterations >= 1, unobservable_elevation_deg in 0..90, skew_frames >= 0)").c_str());
    }
    ChainEstimator(const ChainEstimator &) = delete;

    size_t n() const { return kin.n(); }

    // Frames in order, each warm-started from the one before (a batch cannot be split over threads).
    nb::object estimate(Input kind, const InArray &in, ShapeBuffer &out, nb::object health_obj) {
        const size_t frames = kin.frames_of(kind, in);
        const bool single = in.ndim() == kin.frame_dims(kind).ndim;
        ChainHealthBuffer *health = health_obj.is_none() ? nullptr : nb::cast<ChainHealthBuffer *>(health_obj);
        out.check(n(), frames, single);
        if (health != nullptr && (health->modules != n() || health->frames != frames || health->single != single))
            throw nb::value_error(("health must be ChainHealthBuffer(" + std::to_string(n()) + ", " +
                                   (single ? std::string("-1") : std::to_string(frames)) + ") for this input").c_str());
        const size_t n = this->n(), b = n + 1;
        double *base = out.data.data();
        double *joint = base, *twist = joint + frames * 2 * n, *xyz = twist + frames * n;
        double *matrix = xyz + frames * 3 * b, *rpy = matrix + frames * 9 * b;
        const size_t in_step = frames == 0 ? 0 : in.size() / frames;
        ss_status st = SS_OK;
        size_t f = 0;
        auto run = [&]() {
            for (; f < frames; ++f) {
                ss_shape s{joint + f * 2 * n, twist + f * n, xyz + f * 3 * b, matrix + f * 9 * b, rpy + f * 3 * b};
                const double *src = in.data() + f * in_step;
                switch (kind) {
                case Input::euler: st = ss_chain_from_euler(&chain, src, &s, &scratch); break;
                case Input::quaternion: st = ss_chain_from_quaternion(&chain, src, &s, &scratch); break;
                case Input::matrix: st = ss_chain_from_matrix(&chain, src, &s, &scratch); break;
                case Input::joints: st = SS_ERROR_ARGUMENT; break;
                }
                if (st != SS_OK) return;
                if (health != nullptr) health->store(f, scratch);
            }
        };
        if (frames == 1) {
            run();  // the 100 Hz path: no GIL dance
        } else {
            nb::gil_scoped_release release;
            run();
        }
        if (st != SS_OK) kin.raise_bad_frame(kind, in, f, st, !single);
        return health_obj;
    }

    // A ValueError naming the expected shape unless `a` has exactly `want`.
    void require_shape(const char *name, const InArray &a, std::initializer_list<size_t> want) const {
        bool ok = a.ndim() == want.size();
        size_t k = 0;
        for (size_t d : want) ok = ok && a.shape(k++) == d;
        if (!ok) {
            std::vector<size_t> got, w(want);
            for (size_t i = 0; i < a.ndim(); ++i) got.push_back(a.shape(i));
            throw nb::value_error((std::string(name) + " must have shape " + shape_string(w) + " for a robot with " +
                                   std::to_string(n()) + " modules; got " + shape_string(got)).c_str());
        }
    }

    void set_state(const InArray &world_from_p0, const InArray &joint_deg) {
        require_shape("world_from_p0", world_from_p0, {3, 3});
        require_shape("joint_deg", joint_deg, {n(), 2});
        const ss_status st = ss_chain_set_state(&chain, world_from_p0.data(), joint_deg.data());
        if (st != SS_OK) throw nb::value_error((std::string("set_state: ") + ss_status_string(st)).c_str());
    }

    void set_sensor_accuracy(int sensor, double tilt_accuracy_deg, double heading_accuracy_deg) {
        if (sensor < 0 || (size_t)sensor > n())
            throw nb::value_error(("sensor must be 0.." + std::to_string(n()) + ", got " + std::to_string(sensor)).c_str());
        const ss_status st = ss_chain_set_sensor_accuracy(&chain, sensor, tilt_accuracy_deg, heading_accuracy_deg);
        if (st != SS_OK)
            throw nb::value_error(("sensor " + std::to_string(sensor) + ": accuracies must be finite and > 0 deg (" +
                                   ss_status_string(st) + ")").c_str());
    }

    // used: n+1 flags (bool or integer; 0 drops the sensor), or None for every sensor.
    void set_sensors_used(nb::object used) {
        unsigned char flags[SS_MAX_MODULES + 1];
        if (used.is_none()) {
            std::fill(flags, flags + n() + 1, (unsigned char)1);
        } else {
            using Flags = nb::ndarray<const uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
            Flags a;
            if (!nb::try_cast(used, a))
                throw nb::value_error(("used must be a 1-D array of " + std::to_string(n() + 1) +
                                       " booleans (numpy bool or uint8), or None").c_str());
            if (a.shape(0) != n() + 1)
                throw nb::value_error(("used must have shape (" + std::to_string(n() + 1) + ",) for a robot with " +
                                       std::to_string(n()) + " modules; got (" + std::to_string(a.shape(0)) + ",)").c_str());
            for (size_t i = 0; i <= n(); ++i) flags[i] = a.data()[i] != 0;
        }
        if (ss_chain_set_sensors_used(&chain, flags) != SS_OK) throw nb::value_error("used: at least one sensor must be used");
    }

    nb::object used_flags(nb::handle self) {
        const size_t b = n() + 1;
        return nb::cast(nb::ndarray<nb::numpy, const bool>((const bool *)chain.used, {b}, self), nb::rv_policy::reference_internal,
                        self);
    }

    nb::tuple residuals(const InArray &world_from_platform, const InArray &world_from_p0, const InArray &joint_deg) {
        const size_t n = this->n(), rows = 3 * (n + 1), cols = 2 * n + 3;
        require_shape("world_from_platform", world_from_platform, {n + 1, 3, 3});
        require_shape("world_from_p0", world_from_p0, {3, 3});
        require_shape("joint_deg", joint_deg, {n, 2});
        auto *res = new double[rows], *jac = new double[rows * cols];
        nb::capsule own_res(res, [](void *p) noexcept { delete[] (double *)p; });
        nb::capsule own_jac(jac, [](void *p) noexcept { delete[] (double *)p; });
        const ss_status st = ss_chain_residuals(&chain, world_from_platform.data(), world_from_p0.data(),
                                                joint_deg.data(), res, jac);
        if (st != SS_OK) throw nb::value_error((std::string("residuals: ") + ss_status_string(st)).c_str());
        return nb::make_tuple(nb::ndarray<nb::numpy, double, nb::ndim<2>>(res, {n + 1, 3}, own_res),
                              nb::ndarray<nb::numpy, double, nb::ndim<2>>(jac, {rows, cols}, own_jac));
    }
};

}  // namespace

void bind_sensors(nb::module_ &m);
void bind_csv(nb::module_ &m);

NB_MODULE(_core, m) {
    m.doc() = "snakesense C core (private; use snakesense.Robot)";
    m.attr("MAX_MODULES") = SS_MAX_MODULES;
    m.attr("QUATERNION_NORM_TOLERANCE") = SS_QUATERNION_NORM_TOLERANCE;
    m.attr("SIMD") = ss_shape_simd();  // the pipeline's instruction set on this CPU (ss_shape.h)
    nb::class_<ShapeBuffer>(m, "ShapeBuffer")
        .def(nb::init<size_t, long>(), nb::arg("modules"), nb::arg("frames"))
        .def_prop_ro("array", [](nb::handle self) {
            ShapeBuffer &b = nb::cast<ShapeBuffer &>(self);
            size_t size = b.data.size();
            return nb::ndarray<nb::numpy, double, nb::ndim<1>>(b.data.data(), {size}, self);
        }, nb::rv_policy::reference_internal);
    nb::class_<Kinematics>(m, "Kinematics")
        .def(nb::init<int, const std::string &, const std::vector<double> &, const std::vector<double> &,
                      std::array<double, 3>, std::array<double, 3>>(),
             nb::arg("modules"), nb::arg("joint_order"), nb::arg("d1_mm"), nb::arg("d2_mm"), nb::arg("tool_xyz_mm"),
             nb::arg("tool_rpy_deg"))
        .def_prop_ro("record_size", &Kinematics::record_size)
        .def("set_mounting",
             [](Kinematics &k, int platform, std::array<double, 3> rpy_deg) {
                 ss_status st = ss_robot_set_mounting(&k.robot, platform, rpy_deg.data());
                 if (st != SS_OK)
                     throw nb::value_error(("sensor mounting of platform " + std::to_string(platform) + ": " +
                                            ss_status_string(st)).c_str());
             },
             nb::arg("platform"), nb::arg("rpy_deg"))
        .def("shape_euler", [](const Kinematics &k, nb::handle in, ShapeBuffer &out, int threads) { k.run(Input::euler, InArray(in), out, threads); },
             nb::arg("euler_deg"), nb::arg("out"), nb::arg("threads") = 1)
        .def("shape_quaternion", [](const Kinematics &k, nb::handle in, ShapeBuffer &out, int threads) { k.run(Input::quaternion, InArray(in), out, threads); },
             nb::arg("wxyz"), nb::arg("out"), nb::arg("threads") = 1)
        .def("shape_matrix", [](const Kinematics &k, nb::handle in, ShapeBuffer &out, int threads) { k.run(Input::matrix, InArray(in), out, threads); },
             nb::arg("world_from_platform"), nb::arg("out"), nb::arg("threads") = 1)
        .def("forward", [](const Kinematics &k, nb::handle in, ShapeBuffer &out, int threads) { k.run(Input::joints, InArray(in), out, threads); },
             nb::arg("joint_deg"), nb::arg("out"), nb::arg("threads") = 1);

    nb::class_<ChainHealthBuffer>(m, "ChainHealthBuffer")
        .def(nb::init<size_t, long>(), nb::arg("modules"), nb::arg("frames"))
        .def_prop_ro("iterations", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.iterations, h.dims({})); })
        .def_prop_ro("converged", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.converged, h.dims({})); })
        .def_prop_ro("cost", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.cost, h.dims({})); })
        .def_prop_ro("at_limit_count", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.at_limit_count, h.dims({})); })
        .def_prop_ro("distrusted", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.distrusted, h.dims({h.modules + 1})); })
        .def_prop_ro("dropped", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.dropped, h.dims({h.modules + 1})); })
        .def_prop_ro("unobservable", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.unobservable, h.dims({h.modules})); })
        .def_prop_ro("heading_residual_deg", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.heading_residual_deg, h.dims({h.modules + 1})); })
        .def_prop_ro("tilt_residual_deg", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.tilt_residual_deg, h.dims({h.modules + 1})); })
        .def_prop_ro("tilt_sigma_deg", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.tilt_sigma_deg, h.dims({h.modules + 1})); })
        .def_prop_ro("heading_sigma_deg", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.heading_sigma_deg, h.dims({h.modules + 1})); })
        .def_prop_ro("normal_elevation_deg", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.normal_elevation_deg, h.dims({h.modules})); })
        .def_prop_ro("world_from_p0", [](nb::handle self) { auto &h = nb::cast<ChainHealthBuffer &>(self); return health_view(self, h.world_from_p0, h.dims({3, 3})); });
    nb::class_<ChainEstimator>(m, "ChainEstimator")
        .def(nb::init<const Kinematics &, double, double, const std::string &, const std::string &, double, double, int,
                      double, double, double>(),
             nb::arg("kinematics"), nb::arg("tilt_accuracy_deg") = ss_chain_settings_default.tilt_accuracy_deg,
             nb::arg("heading_accuracy_deg") = ss_chain_settings_default.heading_accuracy_deg,
             nb::arg("heading") = "all", nb::arg("loss") = "cauchy",
             nb::arg("robust_threshold") = ss_chain_settings_default.robust_threshold,
             nb::arg("joint_limit_deg") = 0.0, nb::arg("max_iterations") = ss_chain_settings_default.max_iterations,
             nb::arg("step_tolerance_deg") = ss_chain_settings_default.step_tolerance_deg,
             nb::arg("unobservable_elevation_deg") = ss_chain_settings_default.unobservable_elevation_deg,
             nb::arg("skew_frames") = ss_chain_settings_default.skew_frames)
        .def("estimate", [](ChainEstimator &c, nb::handle in, ShapeBuffer &out, nb::object health) { return c.estimate(Input::euler, InArray(in), out, health); },
             nb::arg("euler_deg"), nb::arg("out"), nb::arg("health") = nb::none())
        .def("estimate_quaternion", [](ChainEstimator &c, nb::handle in, ShapeBuffer &out, nb::object health) { return c.estimate(Input::quaternion, InArray(in), out, health); },
             nb::arg("wxyz"), nb::arg("out"), nb::arg("health") = nb::none())
        .def("estimate_matrix", [](ChainEstimator &c, nb::handle in, ShapeBuffer &out, nb::object health) { return c.estimate(Input::matrix, InArray(in), out, health); },
             nb::arg("world_from_sensor"), nb::arg("out"), nb::arg("health") = nb::none())
        .def("reset", [](ChainEstimator &c) { ss_chain_reset(&c.chain); })
        .def("set_state", [](ChainEstimator &c, nb::handle p0, nb::handle joints) { c.set_state(InArray(p0), InArray(joints)); },
             nb::arg("world_from_p0"), nb::arg("joint_deg"))
        .def("set_sensor_accuracy", &ChainEstimator::set_sensor_accuracy, nb::arg("sensor"), nb::arg("tilt_accuracy_deg"),
             nb::arg("heading_accuracy_deg"))
        .def("set_sensors_used", &ChainEstimator::set_sensors_used, nb::arg("used").none())
        .def_prop_ro("used", [](nb::handle self) { return nb::cast<ChainEstimator &>(self).used_flags(self); })
        .def_prop_ro("started", [](const ChainEstimator &c) { return c.chain.started != 0; })
        .def("residuals", [](ChainEstimator &c, nb::handle platforms, nb::handle p0, nb::handle joints) {
                 return c.residuals(InArray(platforms), InArray(p0), InArray(joints));
             }, nb::arg("world_from_platform"), nb::arg("world_from_p0"), nb::arg("joint_deg"));

    m.def("matrix_from_euler_deg", [](std::array<double, 3> rpy) {
        std::array<double, 9> r{};
        ss_matrix_from_euler_deg(rpy.data(), r.data());
        return r;
    });
    m.def("euler_deg_from_matrix", [](std::array<double, 9> r) {
        std::array<double, 3> rpy{};
        ss_euler_deg_from_matrix(r.data(), rpy.data());
        return rpy;
    });
    bind_sensors(m);
    bind_csv(m);
}
