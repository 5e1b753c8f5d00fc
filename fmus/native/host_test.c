/* A plain C FMI 2.0 co-simulation host for Berth's native vessel FMUs (no Python): proves an FMU runs outside
 * a Python process. Used by tests/integration/test_native_fmus.py.
 *
 *   host_test LIB.so GUID RESOURCE_URI N_INPUTS N_STATES
 *
 * Assumes Berth's value-reference layout (inputs, outputs, then x0.. parameters, current_speed,
 * current_direction, h_int). Instantiates with a logger, sets parameters, initializes, runs 1000 steps of 0.1 s
 * with a constant command, checks that a NaN input is refused (fmi2Discard, logged, state unchanged),
 * terminates, frees, prints the final state and exits 0 if everything held.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

static int n_logged = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s] %s (status %d): ", instance, category, (int)status);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
    n_logged++;
}

#define LOAD(name)                                                                                                   \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);                                                              \
    if (!name) {                                                                                                     \
        fprintf(stderr, "missing symbol %s\n", #name);                                                               \
        return 2;                                                                                                    \
    }

#define OK(call)                                                                                                     \
    do {                                                                                                             \
        fmi2Status s_ = (call);                                                                                      \
        if (s_ != fmi2OK) {                                                                                          \
            fprintf(stderr, "%s returned %d\n", #call, (int)s_);                                                     \
            return 3;                                                                                                \
        }                                                                                                            \
    } while (0)

int main(int argc, char **argv) {
    if (argc != 6) {
        fprintf(stderr, "usage: %s LIB.so GUID RESOURCE_URI N_INPUTS N_STATES\n", argv[0]);
        return 1;
    }
    int n_in = atoi(argv[4]), n_states = atoi(argv[5]);
    if (n_in < 1 || n_in > 16 || n_states < 1 || n_states > 16) return 1;
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep) LOAD(fmi2Terminate)
    LOAD(fmi2FreeInstance) LOAD(fmi2GetVersion)

    if (strcmp(fmi2GetVersion(), "2.0") != 0) return 4;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("host", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 3;
    }
    fmi2ValueReference par[3] = {(fmi2ValueReference)(n_in + n_states + 3),       /* u0 */
                                 (fmi2ValueReference)(2 * n_states + n_in),       /* current_speed */
                                 (fmi2ValueReference)(2 * n_states + n_in + 1)};  /* current_direction */
    fmi2Real par_values[3] = {0.5, 0.2, 1.0};
    OK(fmi2SetReal(c, par, 3, par_values));
    OK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    OK(fmi2EnterInitializationMode(c));
    OK(fmi2ExitInitializationMode(c));

    fmi2ValueReference in_vr[16], out_vr[16];
    fmi2Real cmd[16], state[16], before[16];
    for (int i = 0; i < n_in; i++) {
        in_vr[i] = (fmi2ValueReference)i;
        cmd[i] = 100.0 * (i + 1);
    }
    for (int i = 0; i < n_states; i++) out_vr[i] = (fmi2ValueReference)(n_in + i);
    double t = 0.0;
    for (int k = 0; k < 1000; k++) {
        OK(fmi2SetReal(c, in_vr, (size_t)n_in, cmd));
        OK(fmi2DoStep(c, t, 0.1, fmi2True));
        t += 0.1;
        OK(fmi2GetReal(c, out_vr, (size_t)n_states, state));
    }
    memcpy(before, state, sizeof before);

    /* A NaN input is refused: fmi2Discard, a logged message, the state unchanged. */
    fmi2Real nan_cmd = NAN;
    OK(fmi2SetReal(c, in_vr, 1, &nan_cmd));
    int logged = n_logged;
    fmi2Status s = fmi2DoStep(c, t, 0.1, fmi2True);
    OK(fmi2GetReal(c, out_vr, (size_t)n_states, state));
    if (s != fmi2Discard || n_logged != logged + 1 || memcmp(before, state, sizeof(double) * n_states) != 0) {
        fprintf(stderr, "NaN input: status %d, %d messages, state %s\n", (int)s, n_logged - logged,
                memcmp(before, state, sizeof(double) * n_states) ? "changed" : "unchanged");
        return 5;
    }
    OK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    dlclose(lib);

    int finite = 1;
    printf("t=%.17g state=", t);
    for (int i = 0; i < n_states; i++) {
        printf("%s%.17g", i ? " " : "", state[i]);
        finite &= isfinite(state[i]) != 0;
    }
    printf("\n");
    return finite ? 0 : 6;
}
