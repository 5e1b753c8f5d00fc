/* milliAmpere 3-DOF dynamics in C: the algorithm of fmus/milliampere.py (MilliAmpereModel.advance), with the
 * arithmetic in the same order as the Python so the results are the same doubles.
 *
 * eta_dot = R(psi) nu; M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau = B sat(f) + tau_ext  (thesis 3.2.1-3.2.3,
 * 3.2.9-3.2.10; Pedersen 2019). Each thruster's force vector is scaled to magnitude <= f_max; the external
 * force tau_ext is added after the saturation. Parameters: berth_config.h, generated from
 * fmus/data/milliampere.toml.
 */
#include <float.h>
#include <math.h>

#include "berth_fmu.h"

#define DET (MA_M22 * MA_M33 - MA_M23 * MA_M32)

static const double I22 = MA_M33 / DET, I23 = -MA_M23 / DET, I32 = -MA_M32 / DET, I33 = MA_M22 / DET;

/* Python's math.hypot (CPython 3.11 vector_norm for two coordinates): lossless power-of-two scaling, exact
 * squares by Veltkamp-Dekker splitting, compensated summation and one differential correction of the square
 * root. glibc's hypot() rounds differently in about 0.6 % of cases, which would change when a thruster
 * saturates by one ulp. */
typedef struct {
    double hi, lo;
} Dd;

static Dd dd_split(double x) {
    double t = x * 134217729.0; /* 2**27 + 1 */
    double hi = t - (t - x);
    Dd r = {hi, x - hi};
    return r;
}

static Dd dd_mul(double x, double y) {
    Dd a = dd_split(x), b = dd_split(y);
    double p = a.hi * b.hi;
    double q = a.hi * b.lo + a.lo * b.hi;
    double z = p + q;
    Dd r = {z, p - z + q + a.lo * b.lo};
    return r;
}

static Dd dd_fast_sum(double a, double b) {
    double x = a + b;
    double z = x - a;
    Dd r = {x, b - z};
    return r;
}

static double py_hypot(double x, double y) {
    double v[2] = {fabs(x), fabs(y)};
    double max = 0.0;
    if (v[0] > max) max = v[0];
    if (v[1] > max) max = v[1];
    if (isinf(max)) return max;
    if (isnan(v[0]) || isnan(v[1])) return NAN;
    if (max == 0.0) return max;
    int e;
    frexp(max, &e);
    if (e < -1023) return DBL_MIN * py_hypot(v[0] / DBL_MIN, v[1] / DBL_MIN);
    double scale = ldexp(1.0, -e), csum = 1.0, frac1 = 0.0, frac2 = 0.0;
    Dd pr, sm;
    for (int i = 0; i < 2; i++) {
        double s = v[i] * scale;
        pr = dd_mul(s, s);
        sm = dd_fast_sum(csum, pr.hi);
        csum = sm.hi;
        frac1 += pr.lo;
        frac2 += sm.lo;
    }
    double h = sqrt(csum - 1.0 + (frac1 + frac2));
    pr = dd_mul(-h, h);
    sm = dd_fast_sum(csum, pr.hi);
    csum = sm.hi;
    frac1 += pr.lo;
    frac2 += sm.lo;
    double c = csum - 1.0 + (frac1 + frac2);
    h += c / (2.0 * h);
    return h / scale;
}

double berth_py_hypot(double x, double y) { return py_hypot(x, y); }

/* _saturated_tau: tau = B sat(f). */
static void saturated_tau(const double f[4], double tau[3]) {
    double fx1 = f[0], fy1 = f[1], fx2 = f[2], fy2 = f[3];
    double n1 = py_hypot(fx1, fy1);
    if (n1 > MA_F_MAX) {
        fx1 = fx1 * (MA_F_MAX / n1);
        fy1 = fy1 * (MA_F_MAX / n1);
    }
    double n2 = py_hypot(fx2, fy2);
    if (n2 > MA_F_MAX) {
        fx2 = fx2 * (MA_F_MAX / n2);
        fy2 = fy2 * (MA_F_MAX / n2);
    }
    tau[0] = fx1 + fx2;
    tau[1] = fy1 + fy2;
    tau[2] = MA_X1 * fy1 + MA_X2 * fy2;
}

/* _make_rhs: d/dt [x, y, psi, u, v, r] with the relative velocity nu_r in C and D (current, Fossen 2011 10.3). */
static void rhs(const BerthModel *m, double psi, double u, double v, double r, const double tau[3], double k[6]) {
    double c = cos(psi), s = sin(psi);
    double ur = u - (c * m->vc_north + s * m->vc_east);
    double vr = v - (c * m->vc_east - s * m->vc_north);
    /* _coriolis_terms (3.2.2) */
    double c13 = -MA_M22 * vr - MA_M23 * r;
    double c23 = MA_M11 * ur;
    double cx = c13 * r, cy = c23 * r, cn = -c13 * ur - c23 * vr;
    /* _damping_terms (3.2.3, Pedersen's structure) */
    double au = fabs(ur), av = fabs(vr), ar = fabs(r);
    double d11 = -MA_X_u - MA_X_uu * au - MA_X_uuu * ur * ur;
    double d22 = -MA_Y_v - MA_Y_vv * av - MA_Y_rv * ar - MA_Y_vvv * vr * vr;
    double d23 = -MA_Y_r - MA_Y_vr * av - MA_Y_rr * ar;
    double d32 = -MA_N_v - MA_N_vv * av - MA_N_rv * ar;
    double d33 = -MA_N_r - MA_N_vr * av - MA_N_rr * ar - MA_N_rrr * r * r;
    double dx = d11 * ur, dy = d22 * vr + d23 * r, dn = d32 * vr + d33 * r;
    double a2 = tau[1] - cy - dy, a3 = tau[2] - cn - dn;
    k[0] = c * u - s * v;
    k[1] = s * u + c * v;
    k[2] = r;
    k[3] = (tau[0] - cx - dx) / MA_M11;
    k[4] = I22 * a2 + I23 * a3;
    k[5] = I32 * a2 + I33 * a3;
}

void berth_vessel_initial_state(const double par[BERTH_N_PARAMETERS], double state[BERTH_N_STATES]) {
    for (int i = 0; i < BERTH_N_STATES; i++) state[i] = par[i];
}

void berth_vessel_advance(const BerthModel *m, const double state[BERTH_N_STATES], const double cmd[BERTH_N_INPUTS],
                          const double ext[3], long n, double h_int, double h_last, double out[BERTH_N_STATES]) {
    double x = state[0], y = state[1], psi = state[2], u = state[3], v = state[4], r = state[5];
    double tau[3], k1[6], k2[6], k3[6], k4[6];
    saturated_tau(cmd, tau);
    berth_add_external(ext, tau); /* tau = B sat(f) + tau_ext */
    for (long i = 0; i < n; i++) {
        double h = i < n - 1 ? h_int : h_last;
        double h2 = 0.5 * h;
        rhs(m, psi, u, v, r, tau, k1);
        rhs(m, psi + h2 * k1[2], u + h2 * k1[3], v + h2 * k1[4], r + h2 * k1[5], tau, k2);
        rhs(m, psi + h2 * k2[2], u + h2 * k2[3], v + h2 * k2[4], r + h2 * k2[5], tau, k3);
        rhs(m, psi + h * k3[2], u + h * k3[3], v + h * k3[4], r + h * k3[5], tau, k4);
        double h6 = h / 6.0;
        x += h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]);
        y += h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]);
        psi += h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]);
        u += h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]);
        v += h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]);
        r += h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]);
    }
    out[0] = x;
    out[1] = y;
    out[2] = psi;
    out[3] = u;
    out[4] = v;
    out[5] = r;
}
