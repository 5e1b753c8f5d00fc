/* The FMI-independent part of Berth's native vessel FMUs (see berth_fmu.h).
 *
 * Behaviour follows the pythonfmu wrappers (fmus/_fmu_core.py, VesselCore): parameters and the current are
 * checked when initialization ends; the current inputs are read at the start of each step and the model is
 * rebuilt only when they changed; a step with a non-finite input, an invalid current, a bad step size or a
 * non-finite result is refused with a logged error and BERTH_DISCARD, leaving the instance at the start of the
 * step; the FMU state holds everything (time, inputs, plant state, parameters, whether initialized).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "berth_fmu.h"

#define BERTH_SERIAL_MAGIC "BERTHFMU"
#define BERTH_SERIAL_VERSION 2u

typedef struct {
    char magic[8];
    uint32_t version;
    uint32_t payload;
    char guid[48];
} BerthSerialHeader;

static const char *canonical_name(BerthKind kind, int index) {
    for (int vr = 0; vr < BERTH_N_VARIABLES; vr++) {
        if (BERTH_VARIABLES[vr].kind == kind && BERTH_VARIABLES[vr].index == index) return BERTH_VARIABLES[vr].name;
    }
    return "?";
}

static void defaults(BerthInstance *b) {
    memset(&b->s, 0, sizeof b->s);
    memcpy(b->s.par, BERTH_PARAMETER_DEFAULTS, sizeof b->s.par);
    memcpy(b->s.env, BERTH_ENVIRONMENT_DEFAULTS, sizeof b->s.env);
    berth_vessel_initial_state(b->s.par, b->s.state);
    b->s.mode = BERTH_INSTANTIATED;
    memset(&b->model, 0, sizeof b->model);
}

BerthInstance *berth_new(const char *name, BerthEmit emit, void *host, int logging_on) {
    BerthInstance *b = calloc(1, sizeof *b);
    if (!b) return NULL;
    const char *n = name ? name : "";
    b->name = malloc(strlen(n) + 1);
    if (!b->name) {
        free(b);
        return NULL;
    }
    strcpy(b->name, n);
    b->emit = emit;
    b->host = host;
    b->logging_on = logging_on;
    defaults(b);
    return b;
}

void berth_free(BerthInstance *b) {
    if (!b) return;
    free(b->name);
    free(b);
}

void berth_reset(BerthInstance *b) { defaults(b); }

void berth_log(BerthInstance *b, BerthStatus status, const char *fmt, ...) {
    char raw[768], escaped[1540];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(raw, sizeof raw, fmt, ap);
    va_end(ap);
    /* FMI 1 and 2 loggers take a printf format: a literal '%' must be doubled. */
    size_t j = 0;
    for (size_t i = 0; raw[i] && j + 2 < sizeof escaped; i++) {
        if (raw[i] == '%') escaped[j++] = '%';
        escaped[j++] = raw[i];
    }
    escaped[j] = '\0';
    if (b && b->emit) b->emit(b, status, status >= BERTH_ERROR || status == BERTH_DISCARD ? "logStatusError" : "logStatusWarning", escaped);
}

static double *slot(BerthInstance *b, const BerthVariable *v) {
    switch (v->kind) {
    case BERTH_INPUT: return &b->s.cmd[v->index];
    case BERTH_OUTPUT: return &b->s.state[v->index];
    case BERTH_PARAMETER: return &b->s.par[v->index];
    case BERTH_ENVIRONMENT: return &b->s.env[v->index];
    default: return &b->s.time;
    }
}

BerthStatus berth_set_real(BerthInstance *b, const unsigned int vr[], size_t n, const double value[]) {
    if (n > 0 && (!vr || !value)) {
        berth_log(b, BERTH_ERROR, "%s: set real: NULL value reference or value array", BERTH_MODEL_NAME);
        return BERTH_ERROR;
    }
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= BERTH_N_VARIABLES) {
            berth_log(b, BERTH_ERROR, "%s: set real: unknown value reference %u (0..%d)", BERTH_MODEL_NAME, vr[i],
                      BERTH_N_VARIABLES - 1);
            return BERTH_ERROR;
        }
        const BerthVariable *v = &BERTH_VARIABLES[vr[i]];
        if (v->kind == BERTH_OUTPUT || v->kind == BERTH_TIME) {
            berth_log(b, BERTH_ERROR, "%s: %s is %s and cannot be set", BERTH_MODEL_NAME, v->name,
                      v->kind == BERTH_OUTPUT ? "an output" : "the independent variable");
            return BERTH_ERROR;
        }
        if (v->kind == BERTH_PARAMETER && b->s.mode >= BERTH_STEPPING) {
            berth_log(b, BERTH_ERROR, "%s: parameter %s is fixed: set it before initialization ends",
                      BERTH_MODEL_NAME, v->name);
            return BERTH_ERROR;
        }
        double x = value[i];
        if (!(v->factor == 1.0 && v->offset == 0.0)) x = v->factor * x + v->offset;
        *slot(b, v) = x;
    }
    return BERTH_OK;
}

BerthStatus berth_get_real(BerthInstance *b, const unsigned int vr[], size_t n, double value[]) {
    if (n > 0 && (!vr || !value)) {
        berth_log(b, BERTH_ERROR, "%s: get real: NULL value reference or value array", BERTH_MODEL_NAME);
        return BERTH_ERROR;
    }
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= BERTH_N_VARIABLES) {
            berth_log(b, BERTH_ERROR, "%s: get real: unknown value reference %u (0..%d)", BERTH_MODEL_NAME, vr[i],
                      BERTH_N_VARIABLES - 1);
            return BERTH_ERROR;
        }
        const BerthVariable *v = &BERTH_VARIABLES[vr[i]];
        double x = *slot(b, v);
        if (!(v->factor == 1.0 && v->offset == 0.0)) x = (x - v->offset) / v->factor;
        value[i] = x;
    }
    return BERTH_OK;
}

BerthStatus berth_no_variables(BerthInstance *b, const char *function, const char *type, size_t n) {
    if (n == 0) return BERTH_OK;
    berth_log(b, BERTH_ERROR, "%s: %s: the FMU has no %s variables", BERTH_MODEL_NAME, function, type);
    return BERTH_ERROR;
}

BerthStatus berth_unsupported(BerthInstance *b, const char *function) {
    berth_log(b, BERTH_ERROR, "%s: %s is not supported by this co-simulation FMU", BERTH_MODEL_NAME, function);
    return BERTH_ERROR;
}

void berth_enter_initialization(BerthInstance *b, double start_time) {
    b->s.time = start_time;
    b->s.mode = BERTH_INITIALIZATION;
}

static int differs(double a, double b) { return memcmp(&a, &b, sizeof a) != 0; }

/* The plant model for the current inputs (the Python model's constructor and check_current), rebuilt only if
 * they differ from the ones it was built for (fmus/_fmu_core.py VesselCore._current_model), so a constant
 * current costs two compares per step. An invalid current leaves no valid model and logs why, at
 * initialization (at_init) or in the step from t. */
static BerthStatus current_model(BerthInstance *b, int at_init, double t) {
    double speed = b->s.env[BERTH_E_CURRENT_SPEED], direction = b->s.env[BERTH_E_CURRENT_DIRECTION];
    if (b->model.valid && !differs(speed, b->model.speed) && !differs(direction, b->model.direction)) return BERTH_OK;
    b->model.valid = 0;
    const char *problem = NULL;
    double got = speed;
    if (!(isfinite(speed) && speed >= 0.0)) {
        problem = "current_speed must be a finite speed >= 0 m/s";
    } else if (!isfinite(direction)) {
        problem = "current_direction must be a finite angle in rad";
        got = direction;
    }
    if (problem) {
        char when[64];
        if (at_init) snprintf(when, sizeof when, "at initialization");
        else snprintf(when, sizeof when, "at t = %g s", t);
        berth_log(b, BERTH_ERROR, "%s: bad current (%s, %s) %s: %s, got %.17g%s", BERTH_MODEL_NAME,
                  canonical_name(BERTH_ENVIRONMENT, BERTH_E_CURRENT_SPEED),
                  canonical_name(BERTH_ENVIRONMENT, BERTH_E_CURRENT_DIRECTION), when, problem, got,
                  at_init ? "" : "; the plant was not advanced");
        return BERTH_ERROR;
    }
    b->model.speed = speed;
    b->model.direction = direction;
    b->model.vc_north = speed * cos(direction);
    b->model.vc_east = speed * sin(direction);
    b->model.valid = 1;
    return BERTH_OK;
}

void berth_add_external(const double ext[3], double tau[3]) {
    for (int i = 0; i < 3; i++) {
        if (ext[i] != 0.0) tau[i] = tau[i] + ext[i];
    }
}

BerthStatus berth_exit_initialization(BerthInstance *b) {
    double h_int = b->s.par[BERTH_P_H_INT];
    if (!(isfinite(h_int) && h_int > 0.0)) {
        berth_log(b, BERTH_ERROR, "%s: parameter %s = %.17g must be > 0 s", BERTH_MODEL_NAME,
                  canonical_name(BERTH_PARAMETER, BERTH_P_H_INT), h_int);
        return BERTH_ERROR;
    }
    for (int i = 0; i < BERTH_N_STATES; i++) {
        if (!isfinite(b->s.par[i])) {
            berth_log(b, BERTH_ERROR, "%s: parameter %s = %.17g is not finite", BERTH_MODEL_NAME,
                      canonical_name(BERTH_PARAMETER, i), b->s.par[i]);
            return BERTH_ERROR;
        }
    }
    if (current_model(b, 1, b->s.time) != BERTH_OK) return BERTH_ERROR;
    berth_vessel_initial_state(b->s.par, b->s.state);
    b->s.initialized = 1;
    b->s.mode = BERTH_STEPPING;
    return BERTH_OK;
}

BerthStatus berth_do_step(BerthInstance *b, double current_time, double step_size) {
    if (!b->s.initialized) {
        berth_log(b, BERTH_ERROR, "%s: doStep at t = %g s before initialization", BERTH_MODEL_NAME, current_time);
        return BERTH_DISCARD;
    }
    for (int i = 0; i < BERTH_N_INPUTS; i++) {
        if (!isfinite(b->s.cmd[i])) {
            berth_log(b, BERTH_ERROR, "%s: input %s = %g at t = %g s is not finite; the plant was not advanced",
                      BERTH_MODEL_NAME, canonical_name(BERTH_INPUT, i), b->s.cmd[i], current_time);
            return BERTH_DISCARD;
        }
    }
    const double *ext = &b->s.env[BERTH_E_X_EXT];
    for (int i = 0; i < 3; i++) {
        if (!isfinite(ext[i])) {
            berth_log(b, BERTH_ERROR, "%s: input %s = %g at t = %g s is not finite; the plant was not advanced",
                      BERTH_MODEL_NAME, canonical_name(BERTH_ENVIRONMENT, BERTH_E_X_EXT + i), ext[i], current_time);
            return BERTH_DISCARD;
        }
    }
    if (current_model(b, 0, current_time) != BERTH_OK) return BERTH_DISCARD;
    /* fmus/_rk4.py substeps(): the tolerance absorbs round-off in the ratio (0.1 / 0.01 = 10.000000000000002). */
    double h_int = b->s.par[BERTH_P_H_INT];
    if (!(isfinite(h_int) && h_int > 0.0)) {
        berth_log(b, BERTH_ERROR, "%s: doStep at t = %g s, step %.17g s: h_int must be a finite step > 0 s, got %.17g",
                  BERTH_MODEL_NAME, current_time, step_size, h_int);
        return BERTH_DISCARD;
    }
    if (!(isfinite(step_size) && step_size >= 0.0)) {
        berth_log(b, BERTH_ERROR, "%s: doStep at t = %g s, step %.17g s: t_span must be a finite duration >= 0 s, "
                  "got %.17g", BERTH_MODEL_NAME, current_time, step_size, step_size);
        return BERTH_DISCARD;
    }
    double out[BERTH_N_STATES];
    if (step_size == 0.0) {
        memcpy(out, b->s.state, sizeof out);
    } else {
        double q = ceil(step_size / h_int - 1e-9);
        if (!(q <= 1e9)) {
            berth_log(b, BERTH_ERROR, "%s: doStep at t = %g s, step %.17g s needs %g RK4 substeps of %g s; use a "
                      "shorter step or a longer h_int", BERTH_MODEL_NAME, current_time, step_size, q, h_int);
            return BERTH_DISCARD;
        }
        long n = q < 1.0 ? 1 : (long)q;
        double h_last = step_size - (double)(n - 1) * h_int;
        berth_vessel_advance(&b->model, b->s.state, b->s.cmd, ext, n, h_int, h_last, out);
    }
    for (int i = 0; i < BERTH_N_STATES; i++) {
        if (!isfinite(out[i])) {
            berth_log(b, BERTH_ERROR, "%s: the state became non-finite in the step from t = %g s; reduce %s or "
                      "check the inputs", BERTH_MODEL_NAME, current_time, canonical_name(BERTH_PARAMETER, BERTH_P_H_INT));
            return BERTH_DISCARD;
        }
    }
    memcpy(b->s.state, out, sizeof out);
    b->s.time = current_time + step_size;
    return BERTH_OK;
}

void berth_terminate(BerthInstance *b) { b->s.mode = BERTH_TERMINATED; }

BerthSnapshot *berth_get_state(BerthInstance *b, BerthSnapshot *reuse) {
    BerthSnapshot *s = reuse ? reuse : malloc(sizeof *s);
    if (!s) {
        berth_log(b, BERTH_ERROR, "%s: out of memory saving the FMU state", BERTH_MODEL_NAME);
        return NULL;
    }
    *s = b->s;
    return s;
}

BerthStatus berth_set_state(BerthInstance *b, const BerthSnapshot *state) {
    if (!state) {
        berth_log(b, BERTH_ERROR, "%s: set FMU state: NULL state", BERTH_MODEL_NAME);
        return BERTH_ERROR;
    }
    b->s = *state;
    b->model.valid = 0; /* rebuilt from the restored current at the next step, which refuses an invalid one */
    if (b->s.initialized) {
        b->s.mode = BERTH_STEPPING;
    } else {
        b->s.mode = state->mode == BERTH_INITIALIZATION ? BERTH_INITIALIZATION : BERTH_INSTANTIATED;
    }
    return BERTH_OK;
}

size_t berth_serialized_size(void) { return sizeof(BerthSerialHeader) + sizeof(BerthSnapshot); }

BerthStatus berth_serialize(BerthInstance *b, const BerthSnapshot *state, unsigned char *bytes, size_t size) {
    if (!state || !bytes || size < berth_serialized_size()) {
        berth_log(b, BERTH_ERROR, "%s: serialize FMU state: need a state and a buffer of %zu bytes, got %zu",
                  BERTH_MODEL_NAME, berth_serialized_size(), size);
        return BERTH_ERROR;
    }
    BerthSerialHeader h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, BERTH_SERIAL_MAGIC, 8);
    h.version = BERTH_SERIAL_VERSION;
    h.payload = (uint32_t)sizeof(BerthSnapshot);
    strncpy(h.guid, BERTH_GUID, sizeof h.guid - 1);
    memcpy(bytes, &h, sizeof h);
    memcpy(bytes + sizeof h, state, sizeof *state);
    return BERTH_OK;
}

BerthSnapshot *berth_deserialize(BerthInstance *b, const unsigned char *bytes, size_t size) {
    BerthSerialHeader h;
    if (!bytes || size != berth_serialized_size()) {
        berth_log(b, BERTH_ERROR, "%s: deserialize FMU state: expected %zu bytes, got %zu", BERTH_MODEL_NAME,
                  berth_serialized_size(), size);
        return NULL;
    }
    memcpy(&h, bytes, sizeof h);
    if (memcmp(h.magic, BERTH_SERIAL_MAGIC, 8) != 0 || h.version != BERTH_SERIAL_VERSION ||
        h.payload != sizeof(BerthSnapshot) || strncmp(h.guid, BERTH_GUID, sizeof h.guid) != 0) {
        berth_log(b, BERTH_ERROR, "%s: deserialize FMU state: not a state of this FMU (GUID %s)", BERTH_MODEL_NAME,
                  BERTH_GUID);
        return NULL;
    }
    BerthSnapshot *s = malloc(sizeof *s);
    if (!s) {
        berth_log(b, BERTH_ERROR, "%s: out of memory restoring the FMU state", BERTH_MODEL_NAME);
        return NULL;
    }
    memcpy(s, bytes + sizeof h, sizeof *s);
    return s;
}
