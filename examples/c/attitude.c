/*
 * attitude.c: a C navigation process in miniature. Subscribes to rlgd's
 * stripped rates (rlg/rate, ICD 7) through librlg_client_c, waits until all
 * three axes are valid, integrates SECONDS (default 5) of dither-free angle
 * increments into an attitude quaternion and prints it, with the stream's
 * rate, its sequence continuity and the per-sample rate's RMS.
 *
 *   cargo build --release -p rlg-client-c
 *   cc -std=c11 -O2 -Iinclude examples/c/attitude.c target/release/librlg_client_c.a \
 *      -lpthread -ldl -lm -lrt -o attitude
 *   ./attitude [SECONDS [PREFIX]]     # with `rlgd run` running (same user, same prefix)
 *
 * Exit status: 0 done, 2 no daemon, 3 access denied, 1 anything else.
 */
#define _POSIX_C_SOURCE 200809L
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "rlg_client.h"

#define DEG (180.0 / 3.14159265358979323846)
#define ARCSEC (DEG * 3600.0)

typedef struct {
    double w, x, y, z;
} Quat;

static Quat quat_mul(Quat a, Quat b) {
    Quat r = {
        a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
        a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
        a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
        a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
    };
    return r;
}

/* The rotation by rotation vector v (rad), body frame. */
static Quat quat_exp(const double v[3]) {
    double th = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    double k = th > 1e-12 ? sin(th / 2.0) / th : 0.5;
    Quat r = {cos(th / 2.0), k * v[0], k * v[1], k * v[2]};
    return r;
}

static Quat quat_normalize(Quat q) {
    double n = sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
    Quat r = {q.w / n, q.x / n, q.y / n, q.z / n};
    return r;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static int fail(RlgClient *c, RlgStatus s, const char *what) {
    fprintf(stderr, "attitude: %s: %s\n  (%s)\n", what, rlg_client_last_error(c), rlg_status_str(s));
    rlg_client_close(c);
    return 1;
}

int main(int argc, char **argv) {
    double seconds = argc > 1 ? atof(argv[1]) : 5.0;
    const char *prefix = argc > 2 ? argv[2] : NULL; /* NULL: RLGD_IOX2_PREFIX or the default */
    char err[1024];
    RlgClient *c = NULL;
    RlgStatus s = rlg_client_open(prefix, "rlg-attitude-c", 0, &c, err, sizeof err);
    if (s != RLG_STATUS_OK) {
        fprintf(stderr, "attitude: %s\n  (%s)\n", err, rlg_status_str(s));
        return s == RLG_STATUS_NO_DAEMON ? 2 : s == RLG_STATUS_ACCESS_DENIED ? 3 : 1;
    }

    /* The estimators converge a few seconds after the daemon starts. */
    StrippedRate m;
    RlgVerdict v;
    uint64_t warmup = 0;
    for (;;) {
        s = rlg_client_recv(c, 2000000, &m, &v);
        if (s == RLG_STATUS_TIMEOUT) {
            fprintf(stderr, "attitude: no message for 2 s (daemon stopped?)\n");
            rlg_client_close(c);
            return 1;
        }
        if (s != RLG_STATUS_OK) {
            return fail(c, s, "receive");
        }
        if ((m.valid & RLG_RATE_VALID_ALL) == RLG_RATE_VALID_ALL) {
            break;
        }
        warmup++;
    }

    double angle0[3], angle1[3];
    rlg_client_angle(c, angle0);
    const uint64_t seq0 = m.seq, t0_ns = m.t_ns;
    const double wall0 = now_s();
    Quat q = {1.0, 0.0, 0.0, 0.0};
    uint64_t n = 0, gaps = 0, missing = 0, duplicates = 0, resets = 0, invalid = 0;
    double sq[3] = {0.0, 0.0, 0.0}, peak = 0.0;
    while ((double)(m.t_ns - t0_ns) * 1e-9 < seconds) {
        s = rlg_client_recv(c, 2000000, &m, &v);
        if (s == RLG_STATUS_TIMEOUT) {
            fprintf(stderr, "attitude: no message for 2 s (daemon stopped?)\n");
            break;
        }
        if (s != RLG_STATUS_OK) {
            return fail(c, s, "receive");
        }
        switch (v.kind) {
        case RLG_SEQ_KIND_DUPLICATE: /* seen before: not summed by the library either */
            duplicates++;
            continue;
        case RLG_SEQ_KIND_GAP: /* this process read too slowly: angle lost */
            gaps++;
            missing += v.missing;
            break;
        case RLG_SEQ_KIND_RESET:
            resets++;
            break;
        default:
            break;
        }
        q = quat_normalize(quat_mul(q, quat_exp(m.dtheta_rad)));
        for (int i = 0; i < 3; i++) {
            double r = m.rate_rad_s[i] * DEG;
            sq[i] += r * r;
            peak = fabs(r) > peak ? fabs(r) : peak;
        }
        if ((m.valid & RLG_RATE_VALID_ALL) != RLG_RATE_VALID_ALL) {
            invalid++;
        }
        n++;
    }
    const double wall = now_s() - wall0;
    const double span_s = (double)(m.t_ns - t0_ns) * 1e-9;
    rlg_client_angle(c, angle1);
    RlgStats st;
    rlg_client_stats(c, &st);
    rlg_client_close(c);

    /* yaw-pitch-roll (z-y-x) of the body attitude */
    double roll = atan2(2.0 * (q.w * q.x + q.y * q.z), 1.0 - 2.0 * (q.x * q.x + q.y * q.y));
    double sp = 2.0 * (q.w * q.y - q.z * q.x);
    double pitch = asin(sp > 1.0 ? 1.0 : sp < -1.0 ? -1.0 : sp);
    double yaw = atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z));
    printf("warm-up: %" PRIu64 " samples before all axes were valid\n", warmup);
    printf("samples: %" PRIu64 " after seq %" PRIu64 " up to seq %" PRIu64 "\n", n, seq0, m.seq);
    printf("rate: %.1f Hz by latch time over %.3f s, %.1f Hz received over %.3f s\n",
           span_s > 0 ? (double)n / span_s : 0.0, span_s, wall > 0 ? (double)n / wall : 0.0,
           wall);
    printf("sequence: gaps %" PRIu64 " (%" PRIu64 " periods), duplicates %" PRIu64
           ", resets %" PRIu64 ", not valid %" PRIu64 ", lifetime gaps %" PRIu64 "\n",
           gaps, missing, duplicates, resets, invalid, st.gaps);
    printf("rate rms: %.4f %.4f %.4f deg/s (peak %.3f deg/s)\n", sqrt(sq[0] / (double)n),
           sqrt(sq[1] / (double)n), sqrt(sq[2] / (double)n), peak);
    printf("angle: %.3f %.3f %.3f arcsec\n", (angle1[0] - angle0[0]) * ARCSEC,
           (angle1[1] - angle0[1]) * ARCSEC, (angle1[2] - angle0[2]) * ARCSEC);
    printf("mean rate: %.3f %.3f %.3f deg/h\n", (angle1[0] - angle0[0]) * ARCSEC / span_s,
           (angle1[1] - angle0[1]) * ARCSEC / span_s, (angle1[2] - angle0[2]) * ARCSEC / span_s);
    printf("attitude: roll %.6f pitch %.6f yaw %.6f deg\n", roll * DEG, pitch * DEG, yaw * DEG);
    return 0;
}
