/* The native ReferenceGenerator (reference_fmu.c): the reference is a function of time alone. */
#ifndef REFERENCE_FMU_H
#define REFERENCE_FMU_H

#include "reference.h"

typedef struct {
    int32_t none;
} model_state;
typedef struct {
    bb_reference r;
} model_cache;

#endif
