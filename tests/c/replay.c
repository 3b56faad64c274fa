/* Replays a rig controller run through the C library (tests/test_fmi.py):
 *   replay RIG.json Y.txt   prints u_k for every row y_k of Y.txt (one sample per line).
 * The rig controller file is read and checked by susp_rig_from_json. */
#include <stdio.h>
#include <stdlib.h>
#include "suspension.h"

static char *slurp(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) { perror(path); exit(2); }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = malloc((size_t)n + 1);
    if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) { fprintf(stderr, "read %s\n", path); exit(2); }
    fclose(f);
    buf[n] = '\0';
    *len = (size_t)n;
    return buf;
}

int main(int argc, char **argv) {
    if (argc != 3) { fprintf(stderr, "usage: replay RIG.json Y.txt\n"); return 2; }
    size_t len;
    char *json = slurp(argv[1], &len);
    SuspRig *rig = NULL;
    if (susp_rig_from_json(json, len, &rig) != 0) { fprintf(stderr, "%s\n", susp_last_error()); return 1; }
    size_t m = susp_rig_sensors(rig);
    FILE *f = fopen(argv[2], "r");
    if (!f) { perror(argv[2]); return 2; }
    double y[5], u;
    for (;;) {
        size_t j = 0;
        for (; j < m; j++) if (fscanf(f, "%lf", &y[j]) != 1) break;
        if (j < m) break;
        if (susp_rig_step(rig, y, m, NULL, NULL, &u) != 0) { fprintf(stderr, "%s\n", susp_last_error()); return 1; }
        printf("%.17g\n", u);
    }
    fclose(f);
    susp_rig_free(rig);
    free(json);
    return 0;
}
