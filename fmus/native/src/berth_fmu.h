/* Berth native vessel FMUs: the instance shared by the FMI 1.0, 2.0 and 3.0 layers.
 *
 * One instance struct, one model step. The FMI layers (fmi1.c, fmi2.c, fmi3.c) only translate calls and
 * statuses; everything else (variable access with unit conversion, initialization checks, the checked step,
 * FMU state and its serialization, error messages) lives in berth_core.c, and the dynamics in the vessel's
 * file (milliampere.c or northern_clipper.c), of which exactly one is compiled into an FMU.
 *
 * berth_config.h is generated per FMU by fmus/native/build.py: model identity, the variable table, the
 * vessel's parameters (from fmus/data/<vessel>.toml through fmus.params.load_vessel).
 */
#ifndef BERTH_FMU_H
#define BERTH_FMU_H

#include <stddef.h>
#include <stdint.h>

#include "berth_config.h"

typedef enum { BERTH_OK = 0, BERTH_WARNING = 1, BERTH_DISCARD = 2, BERTH_ERROR = 3, BERTH_FATAL = 4 } BerthStatus;

/* BERTH_INPUT: a thruster command (cmd); BERTH_ENVIRONMENT: an input of the environment (env: the current and
 * the external force); both are causality input. */
typedef enum {
    BERTH_INPUT = 0,
    BERTH_OUTPUT = 1,
    BERTH_PARAMETER = 2,
    BERTH_TIME = 3,
    BERTH_ENVIRONMENT = 4
} BerthKind;

/* Environment inputs (index into BerthSnapshot.env): the ocean current and the external body-frame force. */
#define BERTH_E_CURRENT_SPEED 0
#define BERTH_E_CURRENT_DIRECTION 1
#define BERTH_E_X_EXT 2 /* X_ext, Y_ext, N_ext: env[2..4] */
#define BERTH_N_ENVIRONMENT 5

/* One FMU variable: value reference = its index in BERTH_VARIABLES. SI = factor * value + offset. */
typedef struct {
    const char *name;
    BerthKind kind;
    int index;
    double factor;
    double offset;
} BerthVariable;

typedef enum { BERTH_INSTANTIATED = 0, BERTH_INITIALIZATION = 1, BERTH_STEPPING = 2, BERTH_TERMINATED = 3 } BerthMode;

/* The complete state of an instance (what fmi2GetFMUstate saves), SI units. */
typedef struct {
    double time;
    double cmd[BERTH_N_INPUTS];
    double env[BERTH_N_ENVIRONMENT];
    double state[BERTH_N_STATES];
    double par[BERTH_N_PARAMETERS];
    int32_t initialized;
    int32_t mode;
} BerthSnapshot;

/* Constants derived from the current (the Python model's constructor), for the current it was built for: rebuilt
 * by berth_do_step when the current inputs differ from speed/direction (bitwise) or valid is 0. */
typedef struct {
    double speed;
    double direction;
    int valid;
    double vc_north;
    double vc_east;
} BerthModel;

struct BerthInstance;
typedef void (*BerthEmit)(struct BerthInstance *b, BerthStatus status, const char *category, const char *message);

typedef struct BerthInstance {
    BerthSnapshot s;
    BerthModel model;
    char *name;
    BerthEmit emit;
    void *host;     /* the FMI layer's callbacks */
    int logging_on;
} BerthInstance;

/* Parameter index after the initial state. */
#define BERTH_P_H_INT (BERTH_N_STATES + 0)

extern const BerthVariable BERTH_VARIABLES[BERTH_N_VARIABLES];
extern const double BERTH_PARAMETER_DEFAULTS[BERTH_N_PARAMETERS];
extern const double BERTH_ENVIRONMENT_DEFAULTS[BERTH_N_ENVIRONMENT];

/* berth_core.c */
BerthInstance *berth_new(const char *name, BerthEmit emit, void *host, int logging_on);
void berth_free(BerthInstance *b);
void berth_reset(BerthInstance *b);
void berth_log(BerthInstance *b, BerthStatus status, const char *fmt, ...);
BerthStatus berth_set_real(BerthInstance *b, const unsigned int vr[], size_t n, const double value[]);
BerthStatus berth_get_real(BerthInstance *b, const unsigned int vr[], size_t n, double value[]);
BerthStatus berth_no_variables(BerthInstance *b, const char *function, const char *type, size_t n);
BerthStatus berth_unsupported(BerthInstance *b, const char *function);
void berth_enter_initialization(BerthInstance *b, double start_time);
BerthStatus berth_exit_initialization(BerthInstance *b);
BerthStatus berth_do_step(BerthInstance *b, double current_time, double step_size);
void berth_terminate(BerthInstance *b);
BerthSnapshot *berth_get_state(BerthInstance *b, BerthSnapshot *reuse);
BerthStatus berth_set_state(BerthInstance *b, const BerthSnapshot *state);
size_t berth_serialized_size(void);
BerthStatus berth_serialize(BerthInstance *b, const BerthSnapshot *state, unsigned char *bytes, size_t size);
BerthSnapshot *berth_deserialize(BerthInstance *b, const unsigned char *bytes, size_t size);
/* tau += ext, each component only where ext is non-zero (fmus/_rk4.py add_external: -0.0 + 0.0 is +0.0, and a
 * zero external force must leave the trajectory bit-identical). */
void berth_add_external(const double ext[3], double tau[3]);

/* The vessel file (milliampere.c or northern_clipper.c). */
void berth_vessel_initial_state(const double par[BERTH_N_PARAMETERS], double state[BERTH_N_STATES]);
/* ext: the external body-frame force [X_ext, Y_ext, N_ext] (N, N, N m), added to the thrust. */
void berth_vessel_advance(const BerthModel *m, const double state[BERTH_N_STATES], const double cmd[BERTH_N_INPUTS],
                          const double ext[3], long n, double h_int, double h_last, double out[BERTH_N_STATES]);

#endif
