/*
 * rlg_rate.h: rlgd's navigation output, ICD §7, for C and C++ subscribers.
 *
 * Service RLG_RATE_SERVICE ("rlg/rate"), iceoryx2 publish-subscribe, payload
 * type name RLG_RATE_TYPE_NAME ("StrippedRate"), size 72, alignment 8. An
 * event service of the same name is notified after every publish: wait on
 * its listener instead of polling. Subscribers open the service (they never
 * create it) and may ask for a buffer of up to RLG_RATE_MAX_BUFFER samples.
 *
 * With the iceoryx2 C API, give the payload type as
 * (RLG_RATE_TYPE_NAME, sizeof(StrippedRate), _Alignof(StrippedRate)); with
 * the C++ API the struct carries IOX2_TYPE_NAME itself.
 *
 * The layout matches rlg_ipc::StrippedRate (#[repr(C)]); the crate
 * rlg-client's test c_header.rs checks it against the Rust type. Needs C11
 * or C++11 (the layout is checked at compile time).
 */
#ifndef RLG_RATE_H
#define RLG_RATE_H

#if !defined(__cplusplus) && (!defined(__STDC_VERSION__) || __STDC_VERSION__ < 201112L)
#error "rlg_rate.h needs C11 (_Static_assert, _Alignof) or C++11"
#endif

#include <stddef.h>
#include <stdint.h>

/* Service name (publish-subscribe and event). */
#define RLG_RATE_SERVICE "rlg/rate"
/* iceoryx2 payload type name. */
#define RLG_RATE_TYPE_NAME "StrippedRate"
/* Largest subscriber buffer the service admits, samples. */
#define RLG_RATE_MAX_BUFFER 256

/* StrippedRate.valid: bit i set = axis i converged and healthy. */
#define RLG_RATE_VALID_X ((uint16_t)(1u << 0))
#define RLG_RATE_VALID_Y ((uint16_t)(1u << 1))
#define RLG_RATE_VALID_Z ((uint16_t)(1u << 2))
#define RLG_RATE_VALID_ALL ((uint16_t)0x7u)

/* StrippedRate.flags */
/* An axis estimator (re)started (ICD §7). */
#define RLG_RATE_FLAG_RESTARTED ((uint16_t)(1u << 0))
/* An axis was stripped by fusion with frozen parameters (its worker was late or dead). */
#define RLG_RATE_FLAG_STAND_IN ((uint16_t)(1u << 1))
/* Pulses of earlier samples are missing (a CSV gap or a resync). */
#define RLG_RATE_FLAG_GAP ((uint16_t)(1u << 2))
/* A counter increment was ambiguous (CAN gap too long). */
#define RLG_RATE_FLAG_AMBIGUOUS ((uint16_t)(1u << 3))
/* Republished by a restarted fusion: this seq was published before, with the
   same increments. Sum it only if this seq was never received. */
#define RLG_RATE_FLAG_REPEAT ((uint16_t)(1u << 4))

#ifdef __cplusplus
extern "C" {
#endif

/* One message per INS sample; 72 bytes, align 8, no padding. */
typedef struct StrippedRate {
#ifdef __cplusplus
    /* iceoryx2 C++ API: payload type name (a static member: no storage). */
    static constexpr const char* IOX2_TYPE_NAME = RLG_RATE_TYPE_NAME;
#endif
    uint64_t seq;          /* sample index at the end of the interval */
    uint64_t t_ns;         /* latch time of that sample, CLOCK_MONOTONIC ns */
    double dtheta_rad[3];  /* stripped angle increment since previous message, rad */
    double rate_rad_s[3];  /* dtheta_rad / interval length, rad/s */
    uint32_t span;         /* sample periods covered (1; more after lost samples) */
    uint16_t valid;        /* bit i: axis i converged and healthy (RLG_RATE_VALID_*) */
    uint16_t flags;        /* RLG_RATE_FLAG_* bits */
} StrippedRate;

#ifdef __cplusplus
}
#define RLG_RATE_STATIC_ASSERT(cond, msg) static_assert(cond, msg)
#define RLG_RATE_ALIGNOF(t) alignof(t)
#else
#define RLG_RATE_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)
#define RLG_RATE_ALIGNOF(t) _Alignof(t)
#endif

RLG_RATE_STATIC_ASSERT(sizeof(double) == 8, "ICD 7 needs IEEE-754 binary64 doubles");
RLG_RATE_STATIC_ASSERT(sizeof(StrippedRate) == 72, "StrippedRate must be 72 bytes (ICD 7)");
RLG_RATE_STATIC_ASSERT(RLG_RATE_ALIGNOF(StrippedRate) == 8, "StrippedRate must be 8-aligned (ICD 7)");
RLG_RATE_STATIC_ASSERT(offsetof(StrippedRate, seq) == 0, "StrippedRate.seq at 0");
RLG_RATE_STATIC_ASSERT(offsetof(StrippedRate, t_ns) == 8, "StrippedRate.t_ns at 8");
RLG_RATE_STATIC_ASSERT(offsetof(StrippedRate, dtheta_rad) == 16, "StrippedRate.dtheta_rad at 16");
RLG_RATE_STATIC_ASSERT(offsetof(StrippedRate, rate_rad_s) == 40, "StrippedRate.rate_rad_s at 40");
RLG_RATE_STATIC_ASSERT(offsetof(StrippedRate, span) == 64, "StrippedRate.span at 64");
RLG_RATE_STATIC_ASSERT(offsetof(StrippedRate, valid) == 68, "StrippedRate.valid at 68");
RLG_RATE_STATIC_ASSERT(offsetof(StrippedRate, flags) == 70, "StrippedRate.flags at 70");

#undef RLG_RATE_ALIGNOF
#undef RLG_RATE_STATIC_ASSERT

#endif /* RLG_RATE_H */
