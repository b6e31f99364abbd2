/* The native PerfectObserver: no state of its own (perfect_observer_fmu.c). */
#ifndef PERFECT_OBSERVER_FMU_H
#define PERFECT_OBSERVER_FMU_H

#include <stdint.h>

typedef struct {
    int32_t none;
} model_state;
typedef struct {
    int32_t none;
} model_cache;

#endif
