/*
 * pmsm_types.h - the numeric type switch of the reference firmware.
 *
 * One source, two numeric builds, chosen at compile time:
 *
 *   (default)      floating point, IEEE-754 binary64 `double`. The arithmetic is written
 *                  in the same order as the Python reference (hil/controllers), so on a host with
 *                  SSE2 and the same libm it chooses the same switching states.
 *   -DPMSM_SINGLE  floating point, binary32 `float` (for DSPs with a single-precision FPU,
 *                  e.g. C28x+FPU, where `double` is 32 bit anyway). Not bit-exact.
 *   -DPMSM_FIXED   Q-format fixed point in the style of TI IQmath: `int32_t` with a global
 *                  Q (PMSM_GLOBAL_Q, default 24: range [-128, 128), LSB 2^-24 ~ 6e-8) and
 *                  multiplications/divisions through 64-bit intermediates, saturating.
 *                  All quantities are per unit of these bases (docs/firmware.md):
 *
 *                    current  I_b  = PMSM_BASE_CURRENT_A    150 A
 *                    speed    w_b  = PMSM_BASE_SPEED_RAD_S  2000 electrical rad/s
 *                    voltage  V_b  = PMSM_BASE_VOLTAGE_V    800 V
 *                    cost     G_b  = PMSM_COST_BASE_RAD_S^2 (500 rad/s)^2
 *                    time     T_s  (the control period is folded into the model
 *                                   coefficients: one prediction step = 1)
 *                    angle    a uint32_t fraction of one electrical turn (wraps exactly)
 *                    position int64_t electrical rad in Q32 (unbounded, like theta* on
 *                             the wire)
 *
 * Everything here is C99 with <stdint.h>; no OS, no libm in the fixed build. Bytes are
 * `uint_least8_t` and only their low 8 bits are used, so the code also works where a
 * char is 16 bits wide (TI C28x). `int` may be 16 bits: anything larger uses int32_t.
 *
 * Assumption (holds for GCC, Clang and TI cl2000): `>>` of a negative signed integer is
 * an arithmetic shift (implementation-defined in C99).
 */
#ifndef PMSM_TYPES_H
#define PMSM_TYPES_H

#include <stdint.h>
#include <stddef.h>

typedef uint_least8_t pm_byte;            /* one protocol byte: low 8 bits used */

#if defined(PMSM_FIXED) && defined(PMSM_SINGLE)
#error "choose one of PMSM_FIXED and PMSM_SINGLE"
#endif

/* ---------------------------------------------------------------------------------- */
#ifdef PMSM_FIXED

#ifndef PMSM_GLOBAL_Q
#define PMSM_GLOBAL_Q 24
#endif
#if PMSM_GLOBAL_Q < 16 || PMSM_GLOBAL_Q > 28
#error "PMSM_GLOBAL_Q must be 16 ... 28 (range and resolution, see docs/firmware.md)"
#endif
#ifndef PMSM_BASE_CURRENT_A
#define PMSM_BASE_CURRENT_A 150.0
#endif
#ifndef PMSM_BASE_SPEED_RAD_S
#define PMSM_BASE_SPEED_RAD_S 2000.0
#endif
#ifndef PMSM_BASE_VOLTAGE_V
#define PMSM_BASE_VOLTAGE_V 800.0
#endif
#ifndef PMSM_COST_BASE_RAD_S
#define PMSM_COST_BASE_RAD_S 500.0
#endif

typedef int32_t pm_real;                  /* per unit, Q(PMSM_GLOBAL_Q) */
typedef int32_t pm_cost;                  /* G / G_b, Q(PMSM_GLOBAL_Q), saturating */
typedef int64_t pm_pos;                   /* electrical rad, Q32 */

#define PM_NUMERIC_NAME "fixed"
#define PM_Q PMSM_GLOBAL_Q
#define PM_ONE ((int32_t)1 << PM_Q)
#define PM_REAL_MAX INT32_MAX
#define PM_REAL_MIN INT32_MIN
#define PM_COST_MAX INT32_MAX
#define PM_POS_Q 32

/* double -> IQ at configuration time only (like TI's _IQ(x)); rounds, saturates. */
static inline int32_t pm_iq(double x)
{
    double s = x * (double)PM_ONE;
    if (s >= 2147483647.0)
        return INT32_MAX;
    if (s <= -2147483648.0)
        return INT32_MIN;
    return (int32_t)(s < 0.0 ? s - 0.5 : s + 0.5);
}

/* double -> int64 with rounding and saturation (configuration time only). */
static inline int64_t pm_i64(double x)
{
    if (x >= 9.2e18)
        return INT64_MAX;
    if (x <= -9.2e18)
        return INT64_MIN;
    return (int64_t)(x < 0.0 ? x - 0.5 : x + 0.5);
}

static inline int32_t pm_sat32(int64_t v)
{
    if (v > INT32_MAX)
        return INT32_MAX;
    if (v < INT32_MIN)
        return INT32_MIN;
    return (int32_t)v;
}

/* _IQmpy: (a*b) >> Q through a 64-bit product (truncates toward -inf), saturating. */
static inline int32_t pm_iq_mpy(int32_t a, int32_t b)
{
    return pm_sat32(((int64_t)a * (int64_t)b) >> PM_Q);
}

/* _IQdiv: (a << Q) / b through 64 bits, saturating; b == 0 gives +-max. */
static inline int32_t pm_iq_div(int32_t a, int32_t b)
{
    if (b == 0)
        return a >= 0 ? INT32_MAX : INT32_MIN;
    return pm_sat32(((int64_t)a * (int64_t)PM_ONE) / b);
}

static inline int32_t pm_add(int32_t a, int32_t b) { return pm_sat32((int64_t)a + b); }
static inline int32_t pm_sub(int32_t a, int32_t b) { return pm_sat32((int64_t)a - b); }
static inline int32_t pm_abs(int32_t a) { return a < 0 ? (a == INT32_MIN ? INT32_MAX : -a) : a; }

/* int64 saturating add/sub (positions in Q32) */
static inline int64_t pm_add64(int64_t a, int64_t b)
{
    if (b > 0 && a > INT64_MAX - b)
        return INT64_MAX;
    if (b < 0 && a < INT64_MIN - b)
        return INT64_MIN;
    return a + b;
}

/* ---------------------------------------------------------------------------------- */
#else /* floating point */

#ifdef PMSM_SINGLE
typedef float pm_real;
#define PM_NUMERIC_NAME "float32"
#else
typedef double pm_real;
#define PM_NUMERIC_NAME "float"
#endif
typedef pm_real pm_cost;
typedef pm_real pm_pos;

#endif /* PMSM_FIXED */

/* ---------------------------------------------------------------------------------- */
/* IEEE-754 binary64 on the wire (little-endian bytes -> bits), integer-only.          */

static inline uint64_t pm_rd_u64le(const pm_byte *b)
{
    uint64_t v = 0;
    int k;
    for (k = 7; k >= 0; k--)
        v = (v << 8) | (uint64_t)(b[k] & 0xFFu);
    return v;
}

/*
 * round(x * 2^q) of the binary64 with bits `bits`, saturated to +-limit (limit > 0).
 * Integer arithmetic only (the F2812 has no double hardware). NaN gives 0, +-inf +-limit.
 */
static inline int64_t pm_f64bits_to_fix(uint64_t bits, int q, int64_t limit)
{
    int neg = (int)(bits >> 63);
    int32_t exp = (int32_t)((bits >> 52) & 0x7FFu);
    uint64_t man = bits & 0xFFFFFFFFFFFFFull;
    int32_t shift;
    uint64_t mag;
    if (exp == 0x7FF)
        return man ? 0 : (neg ? -limit : limit);
    if (exp == 0)
        return 0;                          /* zero or subnormal: far below any LSB */
    man |= (uint64_t)1 << 52;              /* value = man * 2^(exp - 1075) */
    shift = exp - 1075 + q;
    if (shift >= 0) {
        if (shift > 10 || (man << shift) > (uint64_t)limit)
            return neg ? -limit : limit;
        mag = man << shift;
    } else if (shift < -63) {
        mag = 0;
    } else {
        int32_t r = -shift;
        mag = (man >> r) + ((man >> (r - 1)) & 1u);   /* round half away from zero */
    }
    if (mag > (uint64_t)limit)
        mag = (uint64_t)limit;
    return neg ? -(int64_t)mag : (int64_t)mag;
}

#endif /* PMSM_TYPES_H */
