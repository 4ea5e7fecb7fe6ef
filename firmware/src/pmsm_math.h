/*
 * pmsm_math.h - sine/cosine of the fixed-point build (an IQmath _IQsinPU/_IQcosPU
 * stand-in): the angle is a uint32_t fraction of one turn, so it wraps exactly.
 */
#ifndef PMSM_MATH_H
#define PMSM_MATH_H

#include <stdint.h>

#define PM_SIN_TABLE_BITS 10
#define PM_SIN_TABLE_N (1L << PM_SIN_TABLE_BITS)

extern const int32_t pm_sin_table[PM_SIN_TABLE_N + 1];   /* Q30 */

/* sin of `turns` (2^32 = one turn) in Q30, linear interpolation in a 1024-entry table */
static inline int32_t pm_sin_turns_q30(uint32_t turns)
{
    uint32_t i = turns >> (32 - PM_SIN_TABLE_BITS);
    /* 16-bit interpolation fraction: bits below the index */
    int32_t frac = (int32_t)((turns >> (16 - PM_SIN_TABLE_BITS)) & 0xFFFFu);
    int32_t a = pm_sin_table[i];
    int32_t b = pm_sin_table[i + 1];
    return a + (int32_t)(((int64_t)(b - a) * frac) >> 16);
}

static inline int32_t pm_cos_turns_q30(uint32_t turns)
{
    return pm_sin_turns_q30(turns + 0x40000000u);
}

#endif /* PMSM_MATH_H */
