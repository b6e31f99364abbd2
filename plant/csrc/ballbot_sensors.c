/* Sensor models of section 6-1 (with the encoder correction of the errata) and the seeded noise
 * generator whose state travels with the plant's state:
 *   gyro = R_b^T w_b + b_g + n_g                      (body frame, (6-3))
 *   acc  = (R_b^T e3 + b_a + n_a) / |.|               (6-5)
 *   mag  = (R_b^T m^ + b_m + n_m) / |.|               (6-6)
 *   enc  = q round((phi + b_e + n_e) / q)             (q = 0: no rounding)
 * Noise: xoshiro256** (Blackman & Vigna) seeded through splitmix64, standard normals by the
 * Box-Muller transform in pairs, BB_N_NOISE(n) draws per sample, only when a noise std is > 0.
 */
#include "ballbot.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static uint64_t splitmix64(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

void bb_rng_seed(bb_rng *r, uint64_t seed)
{
    uint64_t s = seed;
    for (int i = 0; i < 4; i++) r->s[i] = splitmix64(&s);
}

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t next_u64(bb_rng *r)
{
    uint64_t *s = r->s, out = rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return out;
}

/* uniform on (0, 1]: never 0, so that log() is finite */
static double uniform(bb_rng *r) { return ((double)(next_u64(r) >> 11) + 1.0) * 0x1.0p-53; }

static void normal_pair(bb_rng *r, double *a, double *b)
{
    double u1 = uniform(r), u2 = uniform(r), rad = sqrt(-2.0 * log(u1)), t = 6.283185307179586 * u2;
    *a = rad * cos(t);
    *b = rad * sin(t);
}

double bb_rng_normal(bb_rng *r)
{
    double a, b;
    normal_pair(r, &a, &b);
    return a;
}

int bb_sensors_check(int n, const double *bias, const double sigma[4], double enc_quantum, const double mag_field[3],
                     char *msg, size_t len)
{
    static const char *noise[4] = {"gyro_noise", "acc_noise", "mag_noise", "enc_noise"};
    static const char *bname[4] = {"gyro_bias", "acc_bias", "mag_bias", "enc_bias"};
    char buf[160];
    buf[0] = 0;
    for (int k = 0; k < 4 && !buf[0]; k++)
        if (!(isfinite(sigma[k]) && sigma[k] >= 0.0))
            snprintf(buf, sizeof buf, "parameter '%s' must be >= 0 and finite, got %.17g", noise[k], sigma[k]);
    for (int i = 0; i < 9 + n && !buf[0]; i++)
        if (!isfinite(bias[i]))
            snprintf(buf, sizeof buf, "parameter '%s[%d]' must be finite, got %g", bname[i < 9 ? i / 3 : 3],
                     i < 9 ? i % 3 + 1 : i - 8, bias[i]);
    if (!buf[0] && !(isfinite(enc_quantum) && enc_quantum >= 0.0))
        snprintf(buf, sizeof buf, "parameter 'enc_quantum' must be >= 0 and finite, got %.17g", enc_quantum);
    for (int i = 0; i < 3 && !buf[0]; i++)
        if (!isfinite(mag_field[i]))
            snprintf(buf, sizeof buf, "parameter 'mag_field[%d]' must be finite, got %g", i + 1, mag_field[i]);
    if (!buf[0] && mag_field[0] == 0.0 && mag_field[1] == 0.0 && mag_field[2] == 0.0)
        snprintf(buf, sizeof buf, "parameter 'mag_field' must be a non-zero vector");
    if (buf[0]) {
        if (msg && len) snprintf(msg, len, "%s", buf);
        return 0;
    }
    return 1;
}

void bb_sensors_init(bb_sensors *s, int n, const double *bias, const double sigma[4], double enc_quantum,
                     const double mag_field[3])
{
    memset(s, 0, sizeof *s);
    memcpy(s->bias, bias, (9 + n) * sizeof(double));
    memcpy(s->sigma, sigma, 4 * sizeof(double));
    s->enc_quantum = enc_quantum;
    double nm = sqrt(mag_field[0] * mag_field[0] + mag_field[1] * mag_field[1] + mag_field[2] * mag_field[2]);
    for (int i = 0; i < 3; i++) s->m_hat[i] = mag_field[i] / nm;
    s->noisy = sigma[0] > 0.0 || sigma[1] > 0.0 || sigma[2] > 0.0 || sigma[3] > 0.0;
}

static void unit(double v[3])
{
    double nrm = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (nrm == 0.0) return;
    for (int i = 0; i < 3; i++) v[i] = v[i] / nrm;
}

void bb_sensor_readings(const bb_sensors *s, int n, const double Rb[9], const double wb[3], const double *phi,
                        const double *z, double gyro[3], double acc[3], double mag[3], double *enc)
{
    const double *b = s->bias, *sg = s->sigma;
    double g[3] = {0.0, 0.0, 0.0}, mh[3] = {0.0, 0.0, 0.0};
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 3; i++) {
            g[i] += Rb[3 * j + i] * wb[j];                   /* R_b^T w_b */
            mh[i] += Rb[3 * j + i] * s->m_hat[j];            /* R_b^T m^ */
        }
    for (int i = 0; i < 3; i++) {
        gyro[i] = g[i] + b[i] + sg[0] * z[i];
        acc[i] = Rb[6 + i] + b[3 + i] + sg[1] * z[3 + i];     /* row 3 of R_b = R_b^T e3 */
        mag[i] = mh[i] + b[6 + i] + sg[2] * z[6 + i];
    }
    unit(acc);
    unit(mag);
    for (int j = 0; j < n; j++) {
        enc[j] = phi[j] + b[9 + j] + sg[3] * z[9 + j];
        if (s->enc_quantum > 0.0) enc[j] = s->enc_quantum * nearbyint(enc[j] / s->enc_quantum);
    }
}

void bb_fill_outputs(const bb_model *m, const bb_sensors *s, bb_rng *rng, const double *x, double *y)
{
    /* the real outputs, in the order of plant.system.OUTPUTS:
     * R_b (9), R_s (9), omega_b, omega_s, p, v, b3, gyro, acc, mag, enc (n), energy */
    int n = m->n_wheels, nz = BB_N_NOISE(n);
    double z[BB_N_NOISE(BB_MAX_WHEELS) + 1] = {0.0};
    if (s->noisy)
        for (int i = 0; i < nz; i += 2) normal_pair(rng, &z[i], &z[i + 1]);
    const double *Rb = x + BB_X_RB, *ws = x + BB_X_WS, *wb = x + BB_X_WB;
    memcpy(y, Rb, 9 * sizeof(double));
    memcpy(y + 9, x + BB_X_RS, 9 * sizeof(double));
    memcpy(y + 18, wb, 3 * sizeof(double));
    memcpy(y + 21, ws, 3 * sizeof(double));
    memcpy(y + 24, x + BB_X_P, 2 * sizeof(double));
    bb_ball_velocity(m, ws, y + 26);
    y[28] = Rb[2];
    y[29] = Rb[5];
    y[30] = Rb[8];
    bb_sensor_readings(s, n, Rb, wb, x + BB_X_PHI, z, y + 31, y + 34, y + 37, y + 40);
    y[40 + n] = bb_energy(m, Rb, ws, wb);
}
