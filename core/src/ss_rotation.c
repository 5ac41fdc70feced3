#include "snakesense/ss_rotation.h"

#include "ss_math.h"

void ss_matrix_from_euler_deg(const ss_real rpy_deg[3], ss_real m[9]) {
    ss_real ca, sa, cb, sb, cg, sg;
    SS_SINCOS_DEG(rpy_deg[0], &sa, &ca);
    SS_SINCOS_DEG(rpy_deg[1], &sb, &cb);
    SS_SINCOS_DEG(rpy_deg[2], &sg, &cg);
    m[0] = cg * cb;
    m[1] = cg * sb * sa - sg * ca;
    m[2] = cg * sb * ca + sg * sa;
    m[3] = sg * cb;
    m[4] = sg * sb * sa + cg * ca;
    m[5] = sg * sb * ca - cg * sa;
    m[6] = -sb;
    m[7] = cb * sa;
    m[8] = cb * ca;
}

ss_status ss_matrix_from_quaternion(const ss_real q[4], ss_real m[9]) {
    ss_real w = q[0], x = q[1], y = q[2], z = q[3];
    const ss_real n2 = w * w + x * x + y * y + z * z;
    if (!SS_FINITE(n2)) return SS_ERROR_NOT_FINITE;
    {
        const ss_real lo = SS_C(1.0) - (ss_real)SS_QUATERNION_NORM_TOLERANCE;
        const ss_real hi = SS_C(1.0) + (ss_real)SS_QUATERNION_NORM_TOLERANCE;
        if (n2 < lo * lo || n2 > hi * hi) return SS_ERROR_NOT_UNIT;
    }
    {
        const ss_real s = SS_C(2.0) / n2; /* normalises: 2/|q|^2 */
        const ss_real xx = x * x * s, yy = y * y * s, zz = z * z * s;
        const ss_real xy = x * y * s, xz = x * z * s, yz = y * z * s;
        const ss_real wx = w * x * s, wy = w * y * s, wz = w * z * s;
        m[0] = SS_C(1.0) - (yy + zz);
        m[1] = xy - wz;
        m[2] = xz + wy;
        m[3] = xy + wz;
        m[4] = SS_C(1.0) - (xx + zz);
        m[5] = yz - wx;
        m[6] = xz - wy;
        m[7] = yz + wx;
        m[8] = SS_C(1.0) - (xx + yy);
    }
    return SS_OK;
}

void ss_euler_deg_from_matrix(const ss_real m[9], ss_real rpy_deg[3]) {
    const ss_real cos_pitch = SS_SQRT(m[0] * m[0] + m[3] * m[3]);
    const ss_real pitch = SS_ATAN2(-m[6], cos_pitch);
    if (cos_pitch > SS_GIMBAL_EPSILON) {
        rpy_deg[0] = SS_ATAN2(m[7], m[8]) * SS_DEG_FROM_RAD;
        rpy_deg[2] = SS_ATAN2(m[3], m[0]) * SS_DEG_FROM_RAD;
    } else {
        /* Gimbal lock: roll and yaw turn about the same axis; put it all in yaw. */
        rpy_deg[0] = SS_C(0.0);
        rpy_deg[2] = SS_ATAN2(-m[1], m[4]) * SS_DEG_FROM_RAD;
    }
    rpy_deg[1] = pitch * SS_DEG_FROM_RAD;
    /* atan2(-0, x < 0) is -180; the documented range is (-180, 180]. */
    if (rpy_deg[0] <= SS_C(-180.0)) rpy_deg[0] += SS_C(360.0);
    if (rpy_deg[2] <= SS_C(-180.0)) rpy_deg[2] += SS_C(360.0);
}

void ss_quaternion_from_matrix(const ss_real m[9], ss_real q[4]) {
    /* Shepperd's method: pivot on the largest of w, x, y, z. */
    const ss_real tr = m[0] + m[4] + m[8];
    ss_real w, x, y, z, s;
    if (tr >= m[0] && tr >= m[4] && tr >= m[8]) {
        s = SS_SQRT(SS_C(1.0) + tr) * SS_C(2.0);
        w = SS_C(0.25) * s;
        x = (m[7] - m[5]) / s;
        y = (m[2] - m[6]) / s;
        z = (m[3] - m[1]) / s;
    } else if (m[0] >= m[4] && m[0] >= m[8]) {
        s = SS_SQRT(SS_C(1.0) + m[0] - m[4] - m[8]) * SS_C(2.0);
        w = (m[7] - m[5]) / s;
        x = SS_C(0.25) * s;
        y = (m[1] + m[3]) / s;
        z = (m[2] + m[6]) / s;
    } else if (m[4] >= m[8]) {
        s = SS_SQRT(SS_C(1.0) + m[4] - m[0] - m[8]) * SS_C(2.0);
        w = (m[2] - m[6]) / s;
        x = (m[1] + m[3]) / s;
        y = SS_C(0.25) * s;
        z = (m[5] + m[7]) / s;
    } else {
        s = SS_SQRT(SS_C(1.0) + m[8] - m[0] - m[4]) * SS_C(2.0);
        w = (m[3] - m[1]) / s;
        x = (m[2] + m[6]) / s;
        y = (m[5] + m[7]) / s;
        z = SS_C(0.25) * s;
    }
    if (w < SS_C(0.0)) {
        w = -w; x = -x; y = -y; z = -z;
    }
    {
        const ss_real n = SS_SQRT(w * w + x * x + y * y + z * z);
        q[0] = w / n;
        q[1] = x / n;
        q[2] = y / n;
        q[3] = z / n;
    }
}

void ss_matrix_relative(const ss_real a[9], const ss_real b[9], ss_real c[9]) {
    /* c = a^T * b */
    int i, j;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            c[3 * i + j] = a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j];
        }
    }
}

void ss_matrix_multiply(const ss_real a[9], const ss_real b[9], ss_real c[9]) {
    int i, j;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            c[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
        }
    }
}

void ss_matrix_multiply_transposed(const ss_real a[9], const ss_real b[9], ss_real c[9]) {
    int i, j;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            c[3 * i + j] = a[3 * i] * b[3 * j] + a[3 * i + 1] * b[3 * j + 1] + a[3 * i + 2] * b[3 * j + 2];
        }
    }
}
