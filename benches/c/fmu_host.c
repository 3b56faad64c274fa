/* A minimal C host for the benchmark of benches/fmi.py (docs/fmi.md sec. 7): it loads the
 * controller FMU's binary with dlopen, runs N communication steps (set the four measurements,
 * read the demand, doStep) and prints the CPU time per step; then times susp_rig_step of the
 * C library on the same rig file. The controller alone (no plant closing the loop) is not a
 * stable system: both are reset every 1024 steps (fmi2Reset and a new initialization for the
 * FMU), inside the figure, as in `cargo bench --bench rig`.
 *   fmu_host BINARY.so RESOURCES_URI GUID RIG.json N */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "suspension.h"

typedef void *(*inst_t)(const char *, int, const char *, const char *, const void *, int, int);
typedef int (*c0_t)(void *);
typedef int (*setup_t)(void *, int, double, double, int, double);
typedef int (*real_t)(void *, const unsigned *, size_t, double *);
typedef int (*step_t)(void *, double, double, int);

static double cpu(void) {
    struct timespec t;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static char *slurp(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) { perror(path); exit(2); }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *b = malloc((size_t)n + 1);
    if (fread(b, 1, (size_t)n, f) != (size_t)n) exit(2);
    fclose(f);
    *len = (size_t)n;
    return b;
}

int main(int argc, char **argv) {
    if (argc != 6) { fprintf(stderr, "usage: fmu_host BINARY RESOURCES_URI GUID RIG.json N\n"); return 2; }
    long n = atol(argv[5]);
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    inst_t inst = (inst_t)dlsym(h, "fmi2Instantiate");
    setup_t setup = (setup_t)dlsym(h, "fmi2SetupExperiment");
    c0_t enter = (c0_t)dlsym(h, "fmi2EnterInitializationMode"), leave = (c0_t)dlsym(h, "fmi2ExitInitializationMode");
    c0_t reset = (c0_t)dlsym(h, "fmi2Reset");
    real_t set = (real_t)dlsym(h, "fmi2SetReal"), get = (real_t)dlsym(h, "fmi2GetReal");
    step_t step = (step_t)dlsym(h, "fmi2DoStep");
    void *c = inst("bench", 1, argv[3], argv[2], NULL, 0, 0);
    if (!c) { fprintf(stderr, "instantiate failed\n"); return 1; }
    setup(c, 0, 0.0, 0.0, 0, 0.0);
    enter(c);
    leave(c);
    const unsigned in[4] = {0, 1, 2, 3}, out[2] = {200, 201};
    double y[4], d[2], acc = 0.0;
    double t0 = cpu();
    for (long k = 0; k < n; k++) {
        if (k % 1024 == 0 && k) {
            if (reset(c) || setup(c, 0, 0.0, 0.0, 0, 0.0) || enter(c) || leave(c)) { fprintf(stderr, "reset failed\n"); return 1; }
        }
        y[0] = 1e-3 * (k % 7); y[1] = 0.1 * (k % 5); y[2] = 0.3 * (k % 3); y[3] = 1e4 * (k % 11);
        double t = (k % 1024) * 1e-3;
        if (set(c, in, 4, y) || get(c, out, 2, d) || step(c, t, 1e-3, 1)) { fprintf(stderr, "step %ld failed\n", k); return 1; }
        acc += d[0];
    }
    double fmu = (cpu() - t0) / n;
    size_t len;
    char *json = slurp(argv[4], &len);
    SuspRig *rig = NULL;
    if (susp_rig_from_json(json, len, &rig)) { fprintf(stderr, "%s\n", susp_last_error()); return 1; }
    double u;
    t0 = cpu();
    for (long k = 0; k < n; k++) {
        if (k % 1024 == 0) susp_rig_reset(rig);
        y[0] = 1e-3 * (k % 7); y[1] = 0.1 * (k % 5); y[2] = 0.3 * (k % 3); y[3] = 1e4 * (k % 11);
        if (susp_rig_step(rig, y, 4, NULL, NULL, &u)) { fprintf(stderr, "%s\n", susp_last_error()); return 1; }
        acc += u;
    }
    double capi = (cpu() - t0) / n;
    printf("fmu_step_ns %.1f\ncapi_step_ns %.1f\nchecksum %g\n", fmu * 1e9, capi * 1e9, acc);
    susp_rig_free(rig);
    return 0;
}
