/*
 * hexdoor_env._fastpath: the 1 kHz control layer's arithmetic in C (optional).
 *
 * Each function here is a transcription of a numpy / Python-float function of hexdoor_env
 * that computes the same IEEE-754 operations in the same order, so that the results are
 * bit-identical (tests/test_fastpath.py checks it):
 *
 *   rollout          body_control.MassDamper.rollout (Eq. 7 and the Rodrigues rotations)
 *   ik_batch         kinematics.inverse_kinematics_batch (Eqs 2-3 and the reachability flags)
 *   stance_estimate  kinematics.StanceEstimator.estimate (Eq. 5, warm-started)
 *   foot_offsets     gait.TripodGait.offset_list and _predicted_offsets (the step decisions)
 *   gait_ticks       gait.TripodGait.plan's per-tick foot targets and stance flags
 *
 * Elementwise numpy operations are IEEE-exact, so they are written out as they are.  Matrix
 * products are not: numpy hands 2-D products to OpenBLAS, whose kernels accumulate
 * a[0]*b[0] + a[1]*b[1] + a[2]*b[2] with fused multiply-adds (fma below), while a vector times a
 * matrix goes through a plain loop (no fma), and einsum's three-term dot product adds in the
 * order (a0^2 + a2^2) + a1^2.  Those orders were measured on this project's numpy (2.4, OpenBLAS
 * 0.3 Haswell kernels); a numpy that rounds differently makes the two backends disagree at
 * rounding (the tests then say so).  Build with -ffp-contract=off: a compiler that fused other
 * products on its own would break the identity.
 *
 * Anything unusual (non-finite input, a leg whose warm start fails, a rotation fit that does not
 * converge, a one-tick rollout) is answered with "not handled", and the caller runs the Python
 * code, which is the reference.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

/* The packed layouts (LD_*, WC_*, SF_*, GF_*), generated from hexdoor_env/fastpath_layouts.py. */
#include "_fastpath_layouts.h"

#define NUM_LEGS 6

/* ------------------------------------------------------------------ buffers */
typedef struct {
    Py_buffer view;
    int held;
} Buf;

static int get_doubles(PyObject *obj, Buf *b, Py_ssize_t count, int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, flags) < 0) {
        return -1;
    }
    b->held = 1;
    if (b->view.itemsize != 8 || b->view.format == NULL || strcmp(b->view.format, "d") != 0) {
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous float64 array", name);
        return -1;
    }
    if (count >= 0 && b->view.len != count * 8) {
        PyErr_Format(PyExc_ValueError, "%s must hold %zd float64 values, got %zd", name, count,
                     b->view.len / 8);
        return -1;
    }
    return 0;
}

/* A C-contiguous array of ``count`` one-byte items (numpy bool). */
static int get_bytes(PyObject *obj, Buf *b, Py_ssize_t count, int writable, const char *name) {
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0)) < 0) {
        return -1;
    }
    b->held = 1;
    if (b->view.itemsize != 1 || b->view.len != count) {
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous array of %zd bytes", name, count);
        return -1;
    }
    return 0;
}

static void release(Buf *bufs, int n) {
    for (int i = 0; i < n; i++) {
        if (bufs[i].held) {
            PyBuffer_Release(&bufs[i].view);
            bufs[i].held = 0;
        }
    }
}

#define D(b) ((double *)(b).view.buf)

static int expect_args(Py_ssize_t nargs, Py_ssize_t want, const char *function) {
    if (nargs == want) return 0;
    PyErr_Format(PyExc_TypeError, "%s takes %zd arguments, got %zd", function, want, nargs);
    return -1;
}

/* numpy.maximum(a, b) for doubles: a NaN in a propagates. */
static inline double np_maximum(double a, double b) { return (a >= b || a != a) ? a : b; }

/* Python's max(a, 0.0): the first argument unless 0.0 is strictly larger. */
static inline double py_max0(double a) { return (0.0 > a) ? 0.0 : a; }

/* ------------------------------------------------------------------ Eq. 7 */
/*
 * rollout(pose16, v0, action, scale, inv_damping, decay, rise, decay_sum_dt, ticks_dt,
 *         out_poses, out_velocities) -> None
 *
 * MassDamper.rollout for ticks >= 2 (the caller keeps the one-tick case, whose rotation takes a
 * different, Python-float path).
 */
static PyObject *fp_rollout(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (expect_args(nargs, 11, "rollout") < 0) return NULL;
    Buf b[11];
    memset(b, 0, sizeof(b));
    static const char *names[11] = {"pose", "v0", "action", "scale", "inv_damping", "decay", "rise",
                                    "decay_sum_dt", "ticks_dt", "out_poses", "out_velocities"};
    Py_ssize_t n = -1;
    for (int i = 0; i < 11; i++) {
        Py_ssize_t count = -1;
        if (i == 0) count = 16;
        else if (i <= 4) count = 6;
        if (get_doubles(args[i], &b[i], count, i >= 9, names[i]) < 0) goto fail;
    }
    n = b[5].view.len / 8 / 6;
    if (n < 2 || b[5].view.len != n * 48 || b[6].view.len != n * 48 || b[7].view.len != n * 48 ||
        b[8].view.len != n * 8 || b[9].view.len != n * 128 || b[10].view.len != n * 48) {
        PyErr_SetString(PyExc_ValueError, "rollout: inconsistent tick counts (need ticks >= 2)");
        goto fail;
    }
    {
        const double *pose = D(b[0]), *v0 = D(b[1]), *action = D(b[2]), *scale = D(b[3]);
        const double *inv_damping = D(b[4]), *decay = D(b[5]), *rise = D(b[6]);
        const double *decay_sum_dt = D(b[7]), *ticks_dt = D(b[8]);
        double *poses = D(b[9]), *vel = D(b[10]);
        /* wrench_gcs: (action * scale).reshape(2, 3) @ R^T, a 2-D product (fma). */
        double wr[6], v_inf[6];
        for (int a = 0; a < 6; a++) wr[a] = action[a] * scale[a];
        for (int r = 0; r < 2; r++) {
            for (int j = 0; j < 3; j++) {
                const double *row = pose + 4 * j; /* R^T[k][j] = R[j][k] */
                double s = wr[3 * r] * row[0];
                s = fma(wr[3 * r + 1], row[1], s);
                s = fma(wr[3 * r + 2], row[2], s);
                v_inf[3 * r + j] = s * inv_damping[3 * r + j];
            }
        }
        double dv[6];
        for (int a = 0; a < 6; a++) dv[a] = v0[a] - v_inf[a];
        int turning = 0;
        for (Py_ssize_t k = 0; k < n; k++) {
            const double *dk = decay + 6 * k, *rk = rise + 6 * k, *sk = decay_sum_dt + 6 * k;
            double *vk = vel + 6 * k, *pk = poses + 16 * k;
            double tdt = ticks_dt[k];
            double disp[6];
            for (int a = 0; a < 6; a++) {
                vk[a] = dk[a] * v0[a] + rk[a] * v_inf[a];
                disp[a] = sk[a] * dv[a] + tdt * v_inf[a];
            }
            memset(pk, 0, 16 * sizeof(double));
            pk[15] = 1.0;
            for (int i = 0; i < 3; i++) pk[4 * i + 3] = pose[4 * i + 3] + disp[i];
            if (disp[3] != 0.0 || disp[4] != 0.0 || disp[5] != 0.0) turning = 1;
        }
        for (Py_ssize_t k = 0; k < n; k++) {
            double *pk = poses + 16 * k;
            if (!turning) {
                for (int i = 0; i < 3; i++)
                    for (int j = 0; j < 3; j++) pk[4 * i + j] = pose[4 * i + j];
                continue;
            }
            const double *sk = decay_sum_dt + 6 * k;
            double tdt = ticks_dt[k];
            double t[3];
            for (int i = 0; i < 3; i++) t[i] = sk[3 + i] * dv[3 + i] + tdt * v_inf[3 + i];
            /* rotation_vectors_to_matrices: einsum's dot product, then the quaternion form. */
            double angle = sqrt((t[0] * t[0] + t[2] * t[2]) + t[1] * t[1]);
            double half = 0.5 * angle;
            double f = sin(half) / np_maximum(angle, 1e-300);
            double q[3], q2[3], w[3];
            for (int i = 0; i < 3; i++) {
                q[i] = t[i] * f;
                q2[i] = q[i] + q[i];
            }
            double ch = cos(half), ca = cos(angle);
            for (int i = 0; i < 3; i++) w[i] = ch * q2[i];
            /* (w @ _SKEW): columns 1, 2, 3, 5, 6, 7 pick -w2, w1, w2, -w0, -w1, w0 (fma chain
             * over the zeros of the other rows, as the 2-D product computes it). */
            static const double S[3][9] = {{0, 0, 0, 0, 0, -1, 0, 1, 0},
                                           {0, 0, 1, 0, 0, 0, -1, 0, 0},
                                           {0, -1, 0, 1, 0, 0, 0, 0, 0}};
            double rot[9];
            for (int c = 0; c < 9; c++) {
                double s = w[0] * S[0][c];
                s = fma(w[1], S[1][c], s);
                s = fma(w[2], S[2][c], s);
                rot[c] = q2[c / 3] * q[c % 3] + s;
            }
            rot[0] += ca;
            rot[4] += ca;
            rot[8] += ca;
            /* rot @ pose[:3, :3], a 2-D product (fma). */
            for (int i = 0; i < 3; i++) {
                for (int j = 0; j < 3; j++) {
                    double s = rot[3 * i] * pose[j];
                    s = fma(rot[3 * i + 1], pose[4 + j], s);
                    s = fma(rot[3 * i + 2], pose[8 + j], s);
                    pk[4 * i + j] = s;
                }
            }
        }
    }
    release(b, 11);
    Py_RETURN_NONE;
fail:
    release(b, 11);
    return NULL;
}

/* ------------------------------------------------------------------ Eqs 2-3 */
/* The leg data (LD_*): hexdoor_env/_fastpath_layouts.h. */

/*
 * ik_batch(poses, feet, leg_data, out_lengths, out_ok) -> int
 *
 * Fills out_ok (one byte per tick) and returns 0 when every tick is reachable, 1 when some tick
 * is not; returns -1 for non-finite input, with nothing written (the caller runs the reference).
 */
static PyObject *fp_ik_batch(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (expect_args(nargs, 5, "ik_batch") < 0) return NULL;
    Buf b[5];
    memset(b, 0, sizeof(b));
    long status = 0;
    if (get_doubles(args[0], &b[0], -1, 0, "poses") < 0) goto fail;
    Py_ssize_t n = b[0].view.len / 128;
    if (b[0].view.len != n * 128) {
        PyErr_SetString(PyExc_ValueError, "poses must have shape (n, 4, 4)");
        goto fail;
    }
    if (get_doubles(args[1], &b[1], n * 18, 0, "feet") < 0) goto fail;
    if (get_doubles(args[2], &b[2], LD_SIZE, 0, "leg_data") < 0) goto fail;
    if (get_doubles(args[3], &b[3], n * 18, 1, "out_lengths") < 0) goto fail;
    if (get_bytes(args[4], &b[4], n, 1, "out_ok") < 0) goto fail;
    {
        const double *poses = D(b[0]), *feet = D(b[1]), *ld = D(b[2]);
        double *out = D(b[3]);
        unsigned char *ok = (unsigned char *)b[4].view.buf;
        for (Py_ssize_t i = 0; i < n * 16; i++) {
            if (!isfinite(poses[i])) {
                status = -1;
                goto done;
            }
        }
        for (Py_ssize_t i = 0; i < n * 18; i++) {
            if (!isfinite(feet[i])) {
                status = -1;
                goto done;
            }
        }
        const double s = ld[LD_S], h_u = ld[LD_H_U], h_s = ld[LD_H_S], dd = ld[LD_DD];
        const double m2du = ld[LD_MINUS_2DU], cst = ld[LD_CONST], tiny = ld[LD_TINY];
        const double cos_limit = ld[LD_COS_LIMIT], sin_limit = ld[LD_SIN_LIMIT];
        int all_ok = 1;
        for (Py_ssize_t t = 0; t < n; t++) {
            const double *P = poses + 16 * t;
            int tick_ok = 1;
            for (int leg = 0; leg < NUM_LEGS; leg++) {
                const double *f = feet + 18 * t + 3 * leg;
                const double *tr = ld + LD_TRANS + 3 * leg, *lr = ld + LD_ROT + 9 * leg;
                double d0 = f[0] - P[3], d1 = f[1] - P[7], d2 = f[2] - P[11];
                double w[3];
                for (int j = 0; j < 3; j++) { /* (f - o) @ R_body, a 2-D product (fma) */
                    double acc = d0 * P[j];
                    acc = fma(d1, P[4 + j], acc);
                    acc = fma(d2, P[8 + j], acc);
                    w[j] = acc - tr[j];
                }
                double lcs[3];
                for (int j = 0; j < 3; j++) /* w @ R_leg, a vector times a matrix (no fma) */
                    lcs[j] = w[0] * lr[j] + w[1] * lr[3 + j] + w[2] * lr[6 + j];
                double x = lcs[0], y = lcs[1], z = lcs[2];
                /* _ik_core */
                double r0 = x * x + z * z;
                double r1 = r0 + y * y;
                double rxz = sqrt(r0), l1 = sqrt(r1);
                double inv_rxz = 1.0 / np_maximum(rxz, tiny), inv_l1 = 1.0 / np_maximum(l1, tiny);
                double p = l1 - s;
                double common = (p * p + cst) - 2.0 * ((h_u * (p * y + h_s * rxz)) * inv_l1 + (dd * x) * inv_rxz);
                double cross = (m2du * (z * inv_rxz)) * ((p * rxz - h_s * y) * inv_l1);
                double l2 = sqrt(np_maximum(common + cross, 0.0));
                double l3 = sqrt(np_maximum(common - cross, 0.0));
                double *o = out + 18 * t + 3 * leg;
                o[0] = l1;
                o[1] = l2;
                o[2] = l3;
                const double *lo = ld + LD_LO + 3 * leg, *hi = ld + LD_HI + 3 * leg;
                for (int c = 0; c < 3; c++) {
                    if (!(o[c] >= lo[c] && o[c] <= hi[c])) tick_ok = 0;
                }
                if (!(x >= cos_limit * rxz && fabs(y) <= sin_limit * l1)) tick_ok = 0;
            }
            ok[t] = (unsigned char)tick_ok;
            if (!tick_ok) all_ok = 0;
        }
        status = all_ok ? 0 : 1;
    }
done:
    release(b, 5);
    return PyLong_FromLong(status);
fail:
    release(b, 5);
    return NULL;
}

/* ------------------------------------------------------------------ Eq. 5 */
/* The warm-solve constants (WC_*): hexdoor_env/_fastpath_layouts.h. */

/* kinematics/stance_estimator.py, _warm_leg; returns 0 where the Python returns None. */
static int warm_leg(double l1, double l2, double l3, double omega, const double *k, double out[4]) {
    const int max_steps = (int)k[WC_MAX_STEPS], min_steps = (int)k[WC_MIN_STEPS];
    const double step_tol = k[WC_STEP_TOL];
    double p = l1 - k[WC_S];
    double p2 = p * p;
    double rho = sqrt(p2 + k[WC_H_S2]);
    double l2s = l2 * l2, l3s = l3 * l3;
    double a = k[WC_A_PER_RHO] * rho;
    double b = ((0.5 * p2 + k[WC_HALF_CONST]) - 0.25 * (l2s + l3s)) * k[WC_INV_DD];
    double e = ((l2s - l3s) * k[WC_QUARTER_INV_DU]) / rho;
    double e2 = e * e;
    double step = INFINITY;
    for (int step_no = 0; step_no < max_steps; step_no++) {
        double cp2 = 1.0 - omega * omega;
        double s1s = cp2 > 0.0 ? e2 / cp2 : 2.0;
        if (!(s1s < 1.0)) return 0;
        double c1 = sqrt(1.0 - s1s);
        double slope = a - (s1s * omega) / (c1 * cp2);
        if (slope == 0.0) return 0;
        step = ((a * omega + c1) - b) / slope;
        omega -= step;
        if (step_no + 1 >= min_steps && fabs(step) <= step_tol) break;
    }
    double cp2 = 1.0 - omega * omega;
    double s1s = cp2 > 0.0 ? e2 / cp2 : 2.0;
    if (!(s1s < 1.0 && fabs(step) <= step_tol)) return 0;
    double c1 = sqrt(1.0 - s1s);
    double cp = sqrt(cp2);
    double rho_c2 = cp * p + omega * k[WC_H_S];
    if (!(fabs((a * omega + c1) - b) <= k[WC_RESIDUAL_TOL] && c1 >= k[WC_C_MIN] &&
          rho_c2 >= k[WC_C_MIN] * rho))
        return 0;
    double l1_rho = l1 / rho;
    double l1c2 = l1_rho * rho_c2;
    out[0] = l1c2 * c1;
    out[1] = l1_rho * (omega * p - cp * k[WC_H_S]);
    out[2] = ((-l1c2) * e) / cp;
    out[3] = omega;
    return 1;
}

/* Python's max() of nine values: the first of the largest (a NaN first stays). */
static double py_max9(const double v[9]) {
    double m = v[0];
    for (int i = 1; i < 9; i++)
        if (v[i] > m) m = v[i];
    return m;
}

/* kinematics/stance.py, _polar_rotation, without its SVD fallback: returns 0 where it would take it. */
static int polar_rotation(const double m[9], const double *k, double out[9]) {
    double x[9];
    memcpy(x, m, sizeof(x));
    const int max_steps = (int)k[WC_ROT_MAX_STEPS];
    for (int it = 0; it < max_steps; it++) {
        double c[9];
        c[0] = x[4] * x[8] - x[5] * x[7];
        c[1] = x[5] * x[6] - x[3] * x[8];
        c[2] = x[3] * x[7] - x[4] * x[6];
        c[3] = x[2] * x[7] - x[1] * x[8];
        c[4] = x[0] * x[8] - x[2] * x[6];
        c[5] = x[1] * x[6] - x[0] * x[7];
        c[6] = x[1] * x[5] - x[2] * x[4];
        c[7] = x[2] * x[3] - x[0] * x[5];
        c[8] = x[0] * x[4] - x[1] * x[3];
        double det = (x[0] * c[0] + x[1] * c[1]) + x[2] * c[2];
        if (!(det > k[WC_POLAR_MIN_DET])) return 0;
        double h = 0.5 / det;
        double d[9], ad[9];
        for (int i = 0; i < 9; i++) d[i] = h * c[i] - 0.5 * x[i];
        for (int i = 0; i < 9; i++) x[i] = x[i] + d[i];
        for (int i = 0; i < 9; i++) ad[i] = fabs(d[i]);
        if (py_max9(ad) <= k[WC_ROT_STEP_TOL]) {
            memcpy(out, x, sizeof(x));
            return 1;
        }
    }
    return 0;
}

/* a = r^T h for 3x3 row-major matrices, each sum left to right (as the Python writes it). */
static void mul_tn(const double r[9], const double h[9], double a[9]) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) a[3 * i + j] = (r[i] * h[j] + r[3 + i] * h[3 + j]) + r[6 + i] * h[6 + j];
}

/* n = r e, the same way. */
static void mul_nn(const double r[9], const double e[9], double n[9]) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            n[3 * i + j] = (r[3 * i] * e[j] + r[3 * i + 1] * e[3 + j]) + r[3 * i + 2] * e[6 + j];
}

/* kinematics/stance.py, _rotation_near; returns 0 where the Python returns None. */
static int rotation_near(const double hm[9], const double guess[9], const double *k, double out[9]) {
    double r[9], a[9], e[9];
    memcpy(r, guess, sizeof(r));
    const int max_steps = (int)k[WC_ROT_MAX_STEPS];
    for (int it = 0; it < max_steps; it++) {
        mul_tn(r, hm, a); /* A = R^T m */
        double w0 = a[7] - a[5], w1 = a[2] - a[6], w2 = a[3] - a[1];
        double k00 = a[4] + a[8], k11 = a[0] + a[8], k22 = a[0] + a[4];
        double k01 = -0.5 * (a[1] + a[3]), k02 = -0.5 * (a[2] + a[6]), k12 = -0.5 * (a[5] + a[7]);
        double c00 = k11 * k22 - k12 * k12, c11 = k00 * k22 - k02 * k02, c22 = k00 * k11 - k01 * k01;
        double c01 = k02 * k12 - k01 * k22, c02 = k01 * k12 - k02 * k11, c12 = k01 * k02 - k00 * k12;
        double det = (k00 * c00 + k01 * c01) + k02 * c02;
        if (!(k00 > 0.0 && c22 > 0.0 && det > 0.0)) return 0;
        double inv = 0.5 / det;
        double vx = ((c00 * w0 + c01 * w1) + c02 * w2) * inv;
        double vy = ((c01 * w0 + c11 * w1) + c12 * w2) * inv;
        double vz = ((c02 * w0 + c12 * w1) + c22 * w2) * inv;
        double ss = (vx * vx + vy * vy) + vz * vz;
        double f = 2.0 / (1.0 + ss);
        double xy = vx * vy, xz = vx * vz, yz = vy * vz;
        e[0] = 1.0 + f * (vx * vx - ss), e[4] = 1.0 + f * (vy * vy - ss), e[8] = 1.0 + f * (vz * vz - ss);
        e[1] = f * (xy - vz), e[3] = f * (xy + vz);
        e[2] = f * (xz + vy), e[6] = f * (xz - vy);
        e[5] = f * (yz - vx), e[7] = f * (yz + vx);
        double next[9];
        mul_nn(r, e, next); /* R <- R E */
        memcpy(r, next, sizeof(r));
        double m = fabs(vx);
        if (fabs(vy) > m) m = fabs(vy);
        if (fabs(vz) > m) m = fabs(vz);
        if (m <= 0.5 * k[WC_ROT_STEP_TOL]) {
            memcpy(out, r, sizeof(r));
            return 1;
        }
    }
    return 0;
}

/* A ground fit (GF_*): hexdoor_env/_fastpath_layouts.h. */

/* _GroundFit.solve for three feet: _trilaterate, _points_to_matrix, _polar_rotation. */
static int solve_three(const double *fit, const double body[][3], const double *k, double rot[9],
                       double origin[3]) {
    double r1s = (body[0][0] * body[0][0] + body[0][1] * body[0][1]) + body[0][2] * body[0][2];
    double r2s = (body[1][0] * body[1][0] + body[1][1] * body[1][1]) + body[1][2] * body[1][2];
    double r3s = (body[2][0] * body[2][0] + body[2][1] * body[2][1]) + body[2][2] * body[2][2];
    double d = fit[GF_D], i = fit[GF_I], j = fit[GF_J];
    double x = ((r1s - r2s) + d * d) / (2.0 * d);
    double y = (((r1s - r3s) + i * i) + j * j) / (2.0 * j) - (i * x) / j;
    double z = fit[GF_SIGN] * sqrt(py_max0((r1s - x * x) - y * y));
    const double *p1 = fit + GF_P1, *ex = fit + GF_EX, *ey = fit + GF_EY, *ez = fit + GF_EZ;
    for (int c = 0; c < 3; c++) origin[c] = ((p1[c] + x * ex[c]) + y * ey[c]) + z * ez[c];
    /* _points_to_matrix */
    const double a00 = body[0][0], a01 = body[0][1], a02 = body[0][2];
    const double a10 = body[1][0], a11 = body[1][1], a12 = body[1][2];
    const double a20 = body[2][0], a21 = body[2][1], a22 = body[2][2];
    double c00 = a11 * a22 - a12 * a21, c01 = a02 * a21 - a01 * a22, c02 = a01 * a12 - a02 * a11;
    double c10 = a12 * a20 - a10 * a22, c11 = a00 * a22 - a02 * a20, c12 = a02 * a10 - a00 * a12;
    double c20 = a10 * a21 - a11 * a20, c21 = a01 * a20 - a00 * a21, c22 = a00 * a11 - a01 * a10;
    double inv_det = 1.0 / ((a00 * c00 + a01 * c10) + a02 * c20);
    const double *g = fit + GF_GROUND;
    double g00 = g[0] - origin[0], g01 = g[1] - origin[1], g02 = g[2] - origin[2];
    double g10 = g[3] - origin[0], g11 = g[4] - origin[1], g12 = g[5] - origin[2];
    double g20 = g[6] - origin[0], g21 = g[7] - origin[1], g22 = g[8] - origin[2];
    double m[9] = {
        ((c00 * g00 + c01 * g10) + c02 * g20) * inv_det, ((c10 * g00 + c11 * g10) + c12 * g20) * inv_det,
        ((c20 * g00 + c21 * g10) + c22 * g20) * inv_det, ((c00 * g01 + c01 * g11) + c02 * g21) * inv_det,
        ((c10 * g01 + c11 * g11) + c12 * g21) * inv_det, ((c20 * g01 + c21 * g11) + c22 * g21) * inv_det,
        ((c00 * g02 + c01 * g12) + c02 * g22) * inv_det, ((c10 * g02 + c11 * g12) + c12 * g22) * inv_det,
        ((c20 * g02 + c21 * g12) + c22 * g22) * inv_det,
    };
    return polar_rotation(m, k, rot);
}

/* _GroundFit._kabsch with a guess, without its SVD fallback. */
static int solve_kabsch(const double *fit, int n, const double body[][3], const double guess[9],
                        const double *k, double rot[9], double origin[3]) {
    double bx = 0.0, by = 0.0, bz = 0.0;
    for (int i = 0; i < n; i++) bx += body[i][0];
    for (int i = 0; i < n; i++) by += body[i][1];
    for (int i = 0; i < n; i++) bz += body[i][2];
    bx /= n, by /= n, bz /= n;
    double h[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    const double *cen = fit + GF_CENTRED;
    for (int i = 0; i < n; i++) {
        double gx = cen[3 * i], gy = cen[3 * i + 1], gz = cen[3 * i + 2];
        double x = body[i][0] - bx, y = body[i][1] - by, z = body[i][2] - bz;
        h[0] = h[0] + gx * x, h[1] = h[1] + gx * y, h[2] = h[2] + gx * z;
        h[3] = h[3] + gy * x, h[4] = h[4] + gy * y, h[5] = h[5] + gy * z;
        h[6] = h[6] + gz * x, h[7] = h[7] + gz * y, h[8] = h[8] + gz * z;
    }
    if (!rotation_near(h, guess, k, rot)) return 0;
    const double *c = fit + GF_CENTROID;
    origin[0] = c[0] - ((rot[0] * bx + rot[1] * by) + rot[2] * bz);
    origin[1] = c[1] - ((rot[3] * bx + rot[4] * by) + rot[5] * bz);
    origin[2] = c[2] - ((rot[6] * bx + rot[7] * by) + rot[8] * bz);
    return 1;
}

static int read_floats(PyObject *seq, double *out, Py_ssize_t n) {
    if (!PyTuple_Check(seq) || PyTuple_GET_SIZE(seq) != n) return -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *item = PyTuple_GET_ITEM(seq, i);
        if (!PyFloat_CheckExact(item)) return -1;
        out[i] = PyFloat_AS_DOUBLE(item);
    }
    return 0;
}

/*
 * stance_estimate(lengths, rows, frames, constants, omegas, fit, guess, out_pose)
 *     -> None | (rotation 9-tuple, omegas list)
 *
 * StanceEstimator.estimate's warm path: ``rows`` the 0-based stance legs (a tuple of ints),
 * ``frames`` their packed LCS frames (a row of SF_SIZE values each, SF_*), ``omegas`` the
 * previous call's list (float or None per leg), ``fit`` the packed ground fit, ``guess`` the
 * previous rotation (9-tuple) or None.  Writes the pose into ``out_pose`` and returns the new
 * rotation and omegas, or returns None (nothing written) where the Python would need its
 * quartic or its SVD: then the caller runs the reference.
 */
static PyObject *fp_stance_estimate(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (expect_args(nargs, 8, "stance_estimate") < 0) return NULL;
    PyObject *rows = args[1], *omegas = args[4], *guess_obj = args[6];
    if (!PyTuple_Check(rows) || PyTuple_GET_SIZE(rows) < 3 || PyTuple_GET_SIZE(rows) > NUM_LEGS) {
        PyErr_SetString(PyExc_ValueError, "rows must be a tuple of 3 to 6 leg indices");
        return NULL;
    }
    if (!PyList_Check(omegas) || PyList_GET_SIZE(omegas) != NUM_LEGS) {
        PyErr_SetString(PyExc_ValueError, "omegas must be a list of 6 entries");
        return NULL;
    }
    int n = (int)PyTuple_GET_SIZE(rows);
    Buf b[4];
    memset(b, 0, sizeof(b));
    PyObject *result = NULL;
    int leg_of[NUM_LEGS];
    for (int j = 0; j < n; j++) {
        long leg = PyLong_AsLong(PyTuple_GET_ITEM(rows, j));
        if (leg < 0 || leg >= NUM_LEGS) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "rows must be leg indices 0..5");
            return NULL;
        }
        leg_of[j] = (int)leg;
    }
    if (get_doubles(args[0], &b[0], 18, 0, "lengths") < 0) goto fail;
    if (get_doubles(args[2], &b[1], SF_SIZE * n, 0, "frames") < 0) goto fail;
    if (get_doubles(args[3], &b[2], WC_SIZE, 0, "constants") < 0) goto fail;
    if (get_doubles(args[5], &b[3], -1, 0, "fit") < 0) goto fail;
    Buf out;
    memset(&out, 0, sizeof(out));
    if (get_doubles(args[7], &out, 16, 1, "out_pose") < 0) {
        release(&out, 1);
        goto fail;
    }
    {
        const double *len = D(b[0]), *frames = D(b[1]), *k = D(b[2]), *fit = D(b[3]);
        Py_ssize_t fit_len = b[3].view.len / 8;
        double body[NUM_LEGS][3], new_omega[NUM_LEGS];
        double guess[9], rot[9], origin[3];
        int have_guess = 0, solved = 1;
        if (guess_obj != Py_None) {
            if (read_floats(guess_obj, guess, 9) < 0) {
                PyErr_SetString(PyExc_ValueError, "guess must be None or a tuple of 9 floats");
                release(&out, 1);
                goto fail;
            }
            have_guess = 1;
        }
        if (fit_len < 1 || (int)fit[GF_N] != n ||
            fit_len != (n == 3 ? GF_GROUND + 9 : GF_CENTRED + 3 * n)) {
            PyErr_SetString(PyExc_ValueError, "fit does not match the stance");
            release(&out, 1);
            goto fail;
        }
        for (int j = 0; j < n && solved; j++) {
            int leg = leg_of[j];
            PyObject *om = PyList_GET_ITEM(omegas, leg);
            double l1 = len[3 * leg], l2 = len[3 * leg + 1], l3 = len[3 * leg + 2];
            double res[4];
            if (om == Py_None || !PyFloat_CheckExact(om) || !(l1 > k[WC_S] && l2 > 0.0 && l3 > 0.0) ||
                !warm_leg(l1, l2, l3, PyFloat_AS_DOUBLE(om), k, res)) {
                solved = 0;
                break;
            }
            const double *ax = frames + SF_SIZE * j + SF_AXES, *org = frames + SF_SIZE * j + SF_ORIGIN;
            double x = res[0], y = res[1], z = res[2];
            body[j][0] = ((ax[0] * x + ax[1] * y) + ax[2] * z) + org[0];
            body[j][1] = ((ax[3] * x + ax[4] * y) + ax[5] * z) + org[1];
            body[j][2] = ((ax[6] * x + ax[7] * y) + ax[8] * z) + org[2];
            new_omega[j] = res[3];
        }
        if (solved) {
            if (n == 3)
                solved = solve_three(fit, (const double(*)[3])body, k, rot, origin);
            else
                solved = have_guess && solve_kabsch(fit, n, (const double(*)[3])body, guess, k, rot, origin);
        }
        if (!solved) {
            release(&out, 1);
            release(b, 4);
            Py_RETURN_NONE;
        }
        double *pose = D(out);
        for (int i = 0; i < 3; i++) {
            pose[4 * i] = rot[3 * i];
            pose[4 * i + 1] = rot[3 * i + 1];
            pose[4 * i + 2] = rot[3 * i + 2];
            pose[4 * i + 3] = origin[i];
        }
        pose[12] = pose[13] = pose[14] = 0.0;
        pose[15] = 1.0;
        release(&out, 1);
        PyObject *rot_tuple = PyTuple_New(9);
        PyObject *omega_list = PyList_New(NUM_LEGS);
        if (rot_tuple == NULL || omega_list == NULL) goto build_fail;
        for (int i = 0; i < 9; i++) {
            PyObject *v = PyFloat_FromDouble(rot[i]);
            if (v == NULL) goto build_fail;
            PyTuple_SET_ITEM(rot_tuple, i, v);
        }
        for (int i = 0; i < NUM_LEGS; i++) {
            Py_INCREF(Py_None);
            PyList_SET_ITEM(omega_list, i, Py_None);
        }
        for (int j = 0; j < n; j++) {
            PyObject *v = PyFloat_FromDouble(new_omega[j]);
            if (v == NULL) goto build_fail;
            PyList_SetItem(omega_list, leg_of[j], v); /* drops the None */
        }
        result = PyTuple_Pack(2, rot_tuple, omega_list);
    build_fail:
        Py_XDECREF(rot_tuple);
        Py_XDECREF(omega_list);
    }
    release(b, 4);
    return result;
fail:
    release(b, 4);
    return NULL;
}

/* ------------------------------------------------------------------ the 3-3 gait */
/*
 * foot_offsets(feet, nominal_xz, pose, velocity, horizon) -> list of 6 floats
 *
 * TripodGait.offset_list(pose) when velocity is None, else TripodGait._predicted_offsets(pose,
 * velocity, horizon): each foot's horizontal offset from nominal in the body frame, with the body
 * where ``velocity`` takes it in ``horizon`` seconds (body_control.rotation_vector_rows for the turn).
 */
static PyObject *fp_foot_offsets(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (expect_args(nargs, 5, "foot_offsets") < 0) return NULL;
    Buf b[4];
    memset(b, 0, sizeof(b));
    PyObject *result = NULL;
    int predict = args[3] != Py_None;
    double horizon = PyFloat_AsDouble(args[4]);
    if (horizon == -1.0 && PyErr_Occurred()) return NULL;
    if (get_doubles(args[0], &b[0], 18, 0, "feet") < 0) goto done;
    if (get_doubles(args[1], &b[1], 12, 0, "nominal_xz") < 0) goto done;
    if (get_doubles(args[2], &b[2], 16, 0, "pose") < 0) goto done;
    if (predict && get_doubles(args[3], &b[3], 6, 0, "velocity") < 0) goto done;
    {
        const double *feet = D(b[0]), *nominal = D(b[1]), *P = D(b[2]);
        double r[9] = {P[0], P[1], P[2], P[4], P[5], P[6], P[8], P[9], P[10]};
        double o[3] = {P[3], P[7], P[11]};
        if (predict) {
            const double *v = D(b[3]);
            /* rotation_vector_rows(w * horizon) */
            double x = v[3] * horizon, y = v[4] * horizon, z = v[5] * horizon;
            double angle = sqrt((x * x + y * y) + z * z);
            double half = 0.5 * angle;
            double kk = sin(half) / (1e-300 > angle ? 1e-300 : angle);
            double qx = kk * x, qy = kk * y, qz = kk * z;
            double ax = qx + qx, ay = qy + qy, az = qz + qz;
            double c = cos(half);
            double wx = c * ax, wy = c * ay, wz = c * az;
            double d = cos(angle);
            double e[9] = {ax * qx + d, ax * qy - wz, ax * qz + wy, ay * qx + wz, ay * qy + d,
                           ay * qz - wx, az * qx - wy, az * qy + wx, az * qz + d};
            double turned[9];
            mul_nn(e, r, turned); /* Exp(w h) R */
            memcpy(r, turned, sizeof(r));
            for (int i = 0; i < 3; i++) o[i] = o[i] + v[i] * horizon;
        }
        result = PyList_New(NUM_LEGS);
        if (result == NULL) goto done;
        for (int leg = 0; leg < NUM_LEGS; leg++) {
            const double *f = feet + 3 * leg;
            double dx = f[0] - o[0], dy = f[1] - o[1], dz = f[2] - o[2];
            double x = ((dx * r[0] + dy * r[3]) + dz * r[6]) - nominal[2 * leg];
            double z = ((dx * r[2] + dy * r[5]) + dz * r[8]) - nominal[2 * leg + 1];
            PyObject *value = PyFloat_FromDouble(sqrt(x * x + z * z));
            if (value == NULL) {
                Py_CLEAR(result);
                goto done;
            }
            PyList_SET_ITEM(result, leg, value);
        }
    }
done:
    release(b, 4);
    return result;
}

/*
 * gait_ticks(feet, swing_legs, swing_start, swing_travel, blend, lift, landed, out_feet, out_stance)
 *
 * TripodGait.plan's arrays: every foot at ``feet`` (6, 3) on every tick and standing, except the
 * legs of ``swing_legs`` (a tuple of 0-based legs, empty while all stand), which follow
 * ``swing_start + blend * swing_travel`` lifted by ``lift`` and stand once ``landed``.
 */
static PyObject *fp_gait_ticks(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (expect_args(nargs, 9, "gait_ticks") < 0) return NULL;
    PyObject *legs = args[1];
    if (!PyTuple_Check(legs) || PyTuple_GET_SIZE(legs) > NUM_LEGS) {
        PyErr_SetString(PyExc_ValueError, "swing_legs must be a tuple of at most 6 leg indices");
        return NULL;
    }
    int n_swing = (int)PyTuple_GET_SIZE(legs);
    int leg_of[NUM_LEGS];
    for (int j = 0; j < n_swing; j++) {
        long leg = PyLong_AsLong(PyTuple_GET_ITEM(legs, j));
        if (leg < 0 || leg >= NUM_LEGS) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "swing_legs must be leg indices 0..5");
            return NULL;
        }
        leg_of[j] = (int)leg;
    }
    Buf b[8];
    memset(b, 0, sizeof(b));
    if (get_doubles(args[0], &b[0], 18, 0, "feet") < 0) goto fail;
    if (get_doubles(args[7], &b[1], -1, 1, "out_feet") < 0) goto fail;
    Py_ssize_t ticks = b[1].view.len / (18 * 8);
    if (b[1].view.len != ticks * 18 * 8) {
        PyErr_SetString(PyExc_ValueError, "out_feet must have shape (ticks, 6, 3)");
        goto fail;
    }
    if (get_bytes(args[8], &b[2], ticks * NUM_LEGS, 1, "out_stance") < 0) goto fail;
    if (n_swing > 0) {
        if (get_doubles(args[2], &b[3], 3 * n_swing, 0, "swing_start") < 0) goto fail;
        if (get_doubles(args[3], &b[4], 3 * n_swing, 0, "swing_travel") < 0) goto fail;
        if (get_doubles(args[4], &b[5], ticks, 0, "blend") < 0) goto fail;
        if (get_doubles(args[5], &b[6], ticks, 0, "lift") < 0) goto fail;
        if (get_bytes(args[6], &b[7], ticks, 0, "landed") < 0) goto fail;
    }
    {
        const double *feet = D(b[0]);
        double *out = D(b[1]);
        unsigned char *stance = (unsigned char *)b[2].view.buf;
        for (Py_ssize_t t = 0; t < ticks; t++) {
            memcpy(out + 18 * t, feet, 18 * sizeof(double));
            memset(stance + NUM_LEGS * t, 1, NUM_LEGS);
        }
        if (n_swing > 0) {
            const double *start = D(b[3]), *travel = D(b[4]), *blend = D(b[5]), *lift = D(b[6]);
            const unsigned char *landed = (const unsigned char *)b[7].view.buf;
            for (Py_ssize_t t = 0; t < ticks; t++) {
                for (int j = 0; j < n_swing; j++) {
                    double *f = out + 18 * t + 3 * leg_of[j];
                    for (int c = 0; c < 3; c++) f[c] = start[3 * j + c] + blend[t] * travel[3 * j + c];
                    f[1] += lift[t];
                    stance[NUM_LEGS * t + leg_of[j]] = landed[t];
                }
            }
        }
    }
    release(b, 8);
    Py_RETURN_NONE;
fail:
    release(b, 8);
    return NULL;
}

/* ------------------------------------------------------------------ module */
static PyMethodDef methods[] = {
    {"rollout", (PyCFunction)(void (*)(void))fp_rollout, METH_FASTCALL,
     "MassDamper.rollout for ticks >= 2 (see body_control.py)."},
    {"ik_batch", (PyCFunction)(void (*)(void))fp_ik_batch, METH_FASTCALL,
     "inverse_kinematics_batch's arithmetic (see hexdoor_env/kinematics/)."},
    {"foot_offsets", (PyCFunction)(void (*)(void))fp_foot_offsets, METH_FASTCALL,
     "TripodGait.offset_list / _predicted_offsets (see gait.py)."},
    {"gait_ticks", (PyCFunction)(void (*)(void))fp_gait_ticks, METH_FASTCALL,
     "TripodGait.plan's per-tick arrays (see gait.py)."},
    {"stance_estimate", (PyCFunction)(void (*)(void))fp_stance_estimate, METH_FASTCALL,
     "StanceEstimator.estimate's warm path (see hexdoor_env/kinematics/)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_fastpath", "The 1 kHz control layer's arithmetic in C.", -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__fastpath(void) {
    PyObject *m = PyModule_Create(&module);
    /* The layout table this module was built from (hexdoor_env/fastpath.py compares it). */
    if (m != NULL && PyModule_AddStringConstant(m, "LAYOUTS_DIGEST", FASTPATH_LAYOUTS_DIGEST) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
