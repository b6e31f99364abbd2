/* A co-simulation host without Python: runs an exported scenario (ballbot export-ssp) in libcosim
 * through its C API (libcosimc; the libcosimpy wheel ships libcosimc.so) and prints one component's
 * Real variables. docs/other-tools.md shows how to build and run it.
 *
 *   run_ssp PACKAGE.ssp STEP STOP EVERY COMPONENT VR [VR ...]
 *
 * STEP: the base step in s (the package's component periods, osp:StepSizeHint, are multiples of it);
 * STOP: the stop time in s; EVERY: print after every EVERY steps. Prints "t v..." lines, then "libpython mapped: yes|no" (whether the process holds a
 * Python runtime, from /proc/self/maps). Exit code 0, 2 for bad arguments, 3 if the package cannot
 * be loaded (libcosim's message on stderr), 4 if a step fails.
 *
 * Build: cc -O1 -o run_ssp run_ssp.c -L DIR -lcosimc -Wl,-rpath,DIR (DIR holds libcosimc.so). */
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the part of libcosim's C API (cosim.h of libcosimc) this host uses */
typedef int64_t cosim_time_point;
typedef int64_t cosim_duration;
typedef int cosim_slave_index;
typedef uint32_t cosim_value_reference;
typedef struct cosim_execution_s cosim_execution;
typedef struct cosim_observer_s cosim_observer;
#define SLAVE_NAME_MAX_SIZE 1024
typedef struct {
    char name[SLAVE_NAME_MAX_SIZE];
    cosim_slave_index index;
} cosim_slave_info;

cosim_execution *cosim_ssp_fixed_step_execution_create(const char *ssp, bool start_defined, cosim_time_point start,
                                                       cosim_duration step);
int cosim_execution_destroy(cosim_execution *execution);
size_t cosim_execution_get_num_slaves(cosim_execution *execution);
int cosim_execution_get_slave_infos(cosim_execution *execution, cosim_slave_info infos[], size_t n);
cosim_observer *cosim_last_value_observer_create(void);
int cosim_observer_destroy(cosim_observer *observer);
int cosim_execution_add_observer(cosim_execution *execution, cosim_observer *observer);
int cosim_execution_step(cosim_execution *execution, int64_t steps);
int cosim_observer_slave_get_real(cosim_observer *observer, cosim_slave_index slave,
                                  const cosim_value_reference variables[], size_t n, double values[]);
const char *cosim_last_error_message(void);
void cosim_log_set_output_level(int level);   /* 0 trace ... 3 warning, 4 error, 5 fatal */

static int libpython_mapped(void)
{
    char line[4096];
    int found = 0;
    FILE *f = fopen("/proc/self/maps", "r");
    if (!f) return -1;
    while (fgets(line, sizeof line, f)) found |= strstr(line, "libpython") != NULL;
    fclose(f);
    return found;
}

int main(int argc, char **argv)
{
    if (argc < 7) {
        fprintf(stderr, "usage: %s PACKAGE.ssp STEP STOP EVERY COMPONENT VR [VR ...]\n", argv[0]);
        return 2;
    }
    double step = atof(argv[2]), stop = atof(argv[3]);
    long every = atol(argv[4]);
    size_t n = (size_t)(argc - 6);
    if (!(step > 0.0) || !(stop >= step) || every < 1) {
        fprintf(stderr, "run_ssp: STEP must be > 0, STOP >= STEP and EVERY >= 1\n");
        return 2;
    }
    cosim_value_reference *vr = malloc(n * sizeof *vr);
    double *values = malloc(n * sizeof *values);
    for (size_t k = 0; k < n; k++) vr[k] = (cosim_value_reference)strtoul(argv[6 + k], NULL, 10);
    cosim_log_set_output_level(3);                /* libcosim's and the FMUs' warnings and errors */
    int64_t step_ns = (int64_t)(step * 1e9 + 0.5), steps = (int64_t)(stop / step + 0.5);
    cosim_execution *ex = cosim_ssp_fixed_step_execution_create(argv[1], false, 0, step_ns);
    if (!ex) {
        fprintf(stderr, "run_ssp: cannot load %s: %s\n", argv[1], cosim_last_error_message());
        free(vr);
        free(values);
        return 3;
    }
    int rc = 0;
    size_t ns = cosim_execution_get_num_slaves(ex);
    cosim_slave_info *infos = calloc(ns, sizeof *infos);
    cosim_execution_get_slave_infos(ex, infos, ns);
    cosim_slave_index slave = -1;
    for (size_t k = 0; k < ns; k++)
        if (strcmp(infos[k].name, argv[5]) == 0) slave = infos[k].index;
    cosim_observer *obs = cosim_last_value_observer_create();
    if (slave < 0) {
        fprintf(stderr, "run_ssp: the package has no component '%s'\n", argv[5]);
        rc = 2;
    } else if (cosim_execution_add_observer(ex, obs) != 0) {
        fprintf(stderr, "run_ssp: %s\n", cosim_last_error_message());
        rc = 4;
    }
    for (int64_t done = 0; rc == 0 && done + every <= steps; done += every) {
        if (cosim_execution_step(ex, every) != 0) {
            fprintf(stderr, "run_ssp: a step failed: %s\n", cosim_last_error_message());
            rc = 4;
            break;
        }
        cosim_observer_slave_get_real(obs, slave, vr, n, values);
        printf("%.17g", (double)(done + every) * step);
        for (size_t k = 0; k < n; k++) printf(" %.17g", values[k]);
        printf("\n");
    }
    printf("libpython mapped: %s\n", libpython_mapped() ? "yes" : "no");
    cosim_execution_destroy(ex);
    cosim_observer_destroy(obs);
    free(infos);
    free(vr);
    free(values);
    return rc;
}
