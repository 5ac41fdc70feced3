#include "snakesense/ss_rotation.h"

#include "ss_items.h"
#include "ss_math.h"

void ss_matrix_from_euler_deg(const ss_real rpy_deg[3], ss_real m[9]) {
    (void)item_matrix_from_euler(rpy_deg, m, 1, SS_SINCOS_DEG);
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
    item_matrix_from_quaternion(q, m, 1);
    return SS_OK;
}

void ss_euler_deg_from_matrix(const ss_real m[9], ss_real rpy_deg[3]) {
    (void)item_euler(m[0], m[1], m[3], m[4], m[6], m[7], m[8], rpy_deg, SS_ATAN2_3);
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

void ss_matrix_multiply(const ss_real a[9], const ss_real b[9], ss_real c[9]) { item_multiply(a, b, c); }

void ss_matrix_multiply_transposed(const ss_real a[9], const ss_real b[9], ss_real c[9]) {
    int i, j;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            c[3 * i + j] = a[3 * i] * b[3 * j] + a[3 * i + 1] * b[3 * j + 1] + a[3 * i + 2] * b[3 * j + 2];
        }
    }
}
