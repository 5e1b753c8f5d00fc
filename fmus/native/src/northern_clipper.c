/* Northern Clipper 3-DOF dynamics in C: the algorithm of fmus/northern_clipper.py (NorthernClipperModel.advance)
 * with the arithmetic in the same order as the Python so the results are the same doubles.
 *
 * eta_dot = R(psi) nu; M nu_dot + D nu_r = tau = T(alpha) sat(f) + tau_ext  (thesis 3.2.11-3.2.17). Forces clipped to
 * [f_min, f_max]; each azimuth angle on its legal arc moves toward its commanded angle at <= alpha_rate_max,
 * evaluated exactly within each RK4 substep. M^-1 and D come from fmus.params (numpy) through berth_config.h.
 */
#include <math.h>

#include "berth_fmu.h"

static const double LX[3] = {NC_LX0, NC_LX1, NC_LX2}, LY[3] = {NC_LY0, NC_LY1, NC_LY2};
static const double FMIN[3] = {NC_FMIN0, NC_FMIN1, NC_FMIN2}, FMAX[3] = {NC_FMAX0, NC_FMAX1, NC_FMAX2};
static const double AMIN[2] = {NC_AMIN0, NC_AMIN1}, AMAX[2] = {NC_AMAX0, NC_AMAX1};

/* Python's two-argument min() and max(): the first argument unless the second is strictly smaller/larger. */
static double py_min(double a, double b) { return b < a ? b : a; }
static double py_max(double a, double b) { return b > a ? b : a; }

/* Python's float a % b (sign of the divisor). */
static double py_mod(double a, double b) {
    double mod = fmod(a, b);
    if (mod != 0.0) {
        if ((b < 0.0) != (mod < 0.0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod;
}

/* legal_angle(): the representative on the legal arc of the direction alpha; the nearer limit if illegal. */
static double legal_angle(double alpha, double amin, double amax) {
    if (!isfinite(alpha)) return NAN;
    if (amin <= alpha && alpha <= amax) return alpha;
    if (amax - amin >= NC_TWO_PI) return py_min(py_max(alpha, amin), amax);
    double a = amin + py_mod(alpha - amin, NC_TWO_PI);
    if (a <= amax) return a;
    return a - amax <= amin + NC_TWO_PI - a ? amax : amin;
}

static double move_toward(double alpha, double target, double max_change) {
    if (alpha < target) return py_min(alpha + max_change, target);
    return py_max(alpha - max_change, target);
}

/* _tau(): tau = T(alpha) f (3.2.16), plus the external force (advance's thrust_tau). */
static void thrust(double f1, double f2, double f3, double a1, double a2, const double ext[3], double tau[3]) {
    double c1 = cos(a1), s1 = sin(a1), c2 = cos(a2), s2 = sin(a2);
    tau[0] = c1 * f1 + c2 * f2;
    tau[1] = s1 * f1 + s2 * f2 + f3;
    tau[2] = (LX[0] * s1 - LY[0] * c1) * f1 + (LX[1] * s2 - LY[1] * c2) * f2 + LX[2] * f3;
    berth_add_external(ext, tau);
}

static void rhs(const BerthModel *m, double psi, double u, double v, double r, const double tau[3], double k[6]) {
    double c = cos(psi), s = sin(psi);
    double ur = u - (c * m->vc_north + s * m->vc_east);
    double vr = v - (c * m->vc_east - s * m->vc_north);
    double a1 = tau[0] - (NC_D11 * ur + NC_D12 * vr + NC_D13 * r);
    double a2 = tau[1] - (NC_D21 * ur + NC_D22 * vr + NC_D23 * r);
    double a3 = tau[2] - (NC_D31 * ur + NC_D32 * vr + NC_D33 * r);
    k[0] = c * u - s * v;
    k[1] = s * u + c * v;
    k[2] = r;
    k[3] = NC_I11 * a1 + NC_I12 * a2 + NC_I13 * a3;
    k[4] = NC_I21 * a1 + NC_I22 * a2 + NC_I23 * a3;
    k[5] = NC_I31 * a1 + NC_I32 * a2 + NC_I33 * a3;
}

void berth_vessel_initial_state(const double par[BERTH_N_PARAMETERS], double state[BERTH_N_STATES]) {
    for (int i = 0; i < BERTH_N_STATES; i++) state[i] = par[i];
    state[6] = legal_angle(state[6], AMIN[0], AMAX[0]);
    state[7] = legal_angle(state[7], AMIN[1], AMAX[1]);
}

void berth_vessel_advance(const BerthModel *m, const double state[BERTH_N_STATES], const double cmd[BERTH_N_INPUTS],
                          const double ext[3], long n, double h_int, double h_last, double out[BERTH_N_STATES]) {
    double x = state[0], y = state[1], psi = state[2], u = state[3], v = state[4], r = state[5];
    /* _forces() */
    double f1 = py_min(py_max(cmd[0], FMIN[0]), FMAX[0]);
    double f2 = py_min(py_max(cmd[1], FMIN[1]), FMAX[1]);
    double f3 = py_min(py_max(cmd[2], FMIN[2]), FMAX[2]);
    double t1 = legal_angle(cmd[3], AMIN[0], AMAX[0]);
    double t2 = legal_angle(cmd[4], AMIN[1], AMAX[1]);
    double a1 = legal_angle(state[6], AMIN[0], AMAX[0]);
    double a2 = legal_angle(state[7], AMIN[1], AMAX[1]);
    const double rate = NC_RATE;
    double tau0[3], tau_mid[3], tau_end[3], k1[6], k2[6], k3[6], k4[6];
    thrust(f1, f2, f3, a1, a2, ext, tau_end);
    for (long i = 0; i < n; i++) {
        double h = i < n - 1 ? h_int : h_last;
        double h2 = 0.5 * h;
        tau0[0] = tau_end[0];
        tau0[1] = tau_end[1];
        tau0[2] = tau_end[2];
        if (a1 == t1 && a2 == t2) {
            tau_mid[0] = tau0[0];
            tau_mid[1] = tau0[1];
            tau_mid[2] = tau0[2];
        } else {
            thrust(f1, f2, f3, move_toward(a1, t1, rate * h2), move_toward(a2, t2, rate * h2), ext, tau_mid);
            a1 = move_toward(a1, t1, rate * h);
            a2 = move_toward(a2, t2, rate * h);
            thrust(f1, f2, f3, a1, a2, ext, tau_end);
        }
        rhs(m, psi, u, v, r, tau0, k1);
        rhs(m, psi + h2 * k1[2], u + h2 * k1[3], v + h2 * k1[4], r + h2 * k1[5], tau_mid, k2);
        rhs(m, psi + h2 * k2[2], u + h2 * k2[3], v + h2 * k2[4], r + h2 * k2[5], tau_mid, k3);
        rhs(m, psi + h * k3[2], u + h * k3[3], v + h * k3[4], r + h * k3[5], tau_end, k4);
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
    out[6] = a1;
    out[7] = a2;
}
