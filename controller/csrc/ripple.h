/* The omni-wheel ripple canceller (thesis 8-1, first implementation recommendation;
 * docs/ripple.md): an estimator of each wheel's ripple, scheduled on the measured wheel angles,
 * and the feedforward that subtracts it from the commanded torque.
 *
 * The ripple of wheel j is periodic in its angle phi_j with n row switches a turn:
 *
 *   r_j(phi_j) = sum_h a_jh sin(h n phi_j) + b_jh cos(h n phi_j),  h = 1 .. harmonics,
 *
 * so that A_jh = |(a_jh, b_jh)| and psi_jh = atan2(b_jh, a_jh) are the amplitude and phase of
 * A sin(h n phi + psi). It is measured in the sphere's equation of (4-55), which has neither
 * gravity nor the body's disturbance in it:
 *
 *   y = M11 a_s + M12 a_b + h1 - B_s u_bar = B_s Phi_bar theta - D_s,   B_s = (r_s / r_w) R_b W,
 *
 * the rates a_b = R_b Omega_dot (gyro) and a_s = R_b [Omega_dot + Omega x C^+ phi_dot + C^+ phi_dd]
 * (encoders, C = (r_s / r_w) W^T; Omega, in the velocity terms, the observer's) as
 * triangle-weighted means over span samples either side, u_bar and Phi_bar the same means of the
 * applied torque and of the regressors sin(h n phi), cos(h n phi), D_s the sphere's friction
 * (4-53, errata) with its 12 coefficients estimated beside the ripple's. y and its regressors are
 * high-passed alike (time constant highpass), so that what varies slowly (a wheel at rest, the
 * model's error) carries no information once it has been seen; the high-pass starts from zero, so
 * that what the first window shows (a wheel held at rest against its ripple) does count. A Kalman
 * filter estimates theta, each coefficient a mean-reverting random walk (prior standard deviation,
 * memory); the canceller uses and reports each harmonic's estimate shrunk by
 * max(0, 1 - k^2 / z^2), z its distance from zero in posterior standard deviations
 * (k = threshold), so that an estimate within noise of zero is zero. The canceller's torque is
 *
 *   tau = tau_cmd - r_hat(phi_next),  phi_next = enc + (enc - enc_prev) / 2
 *
 * (the wheel angle in the middle of the next sample). The attitude and the body rate come from an
 * observer: the gyro's own bias would enter the velocity terms. Compiled into the model library
 * (bound by controller/ripple.py) and into the RippleCanceller FMUs. Pure C99: the caller owns
 * the state.
 */
#ifndef BB_RIPPLE_H
#define BB_RIPPLE_H

#include "ballbot.h"

#define BB_RIP_MAX_HARMONICS 2
#define BB_RIP_MAX_SPAN 16
#define BB_RIP_MAX_COEF (BB_MAX_WHEELS * 2 * BB_RIP_MAX_HARMONICS)
/* doubles of state for n wheels at most (bb_ripple_state_size at the largest span and harmonics) */
#define BB_RIP_STATE_MAX(n) (1 + (2 * BB_RIP_MAX_SPAN + 1) * (2 * (n) + 6) + (4 * (n) + 12) * (4 * (n) + 16) + 3)
/* per wheel out: ripple torque subtracted, amplitude and phase of each harmonic */
#define BB_RIP_OUT_PER_WHEEL (1 + 2 * BB_RIP_MAX_HARMONICS)

/* status bits of bb_ripple_update */
#define BB_RIP_INPUT_NONFINITE 1   /* an input (torque, encoder, gyro, attitude) is not finite */
#define BB_RIP_NOT_ROTATION 2      /* the attitude estimate R_b is not a rotation */
#define BB_RIP_NONFINITE 4         /* the filter became non-finite (never with valid inputs) */

typedef struct {
    double switches;            /* n: contact-row switches per wheel revolution */
    int32_t harmonics;          /* 1 or 2 */
    int32_t span;               /* m: samples either side of the second difference */
    double amplitude_prior;     /* N m: prior standard deviation of each harmonic coefficient */
    double memory;              /* s: their mean-reversion time */
    double highpass;            /* s: time constant of the high-pass on the measurement and its regressors */
    double residual_noise;      /* N m: standard deviation of the residual of the sphere's equation */
    double threshold;           /* k: an estimate within k posterior standard deviations of zero counts as zero */
    double tau_max;             /* N m: the motor limit the plant clips the torque at, 0 = none */
    int32_t cancel;             /* subtract the estimate (0: estimate only, tau = tau_cmd) */
    int32_t use_friction;       /* the model's friction in the accelerations it explains (known friction) */
} bb_ripple_params;

/* BB_RIP_MAX_HARMONICS and BB_RIP_MAX_SPAN, for the Python binding (controller/_core.py) */
BB_API extern const int bb_ripple_max_harmonics;
BB_API extern const int bb_ripple_max_span;
/* 1 if the parameters are valid, else 0 and msg naming the parameter */
BB_API int bb_ripple_check(const bb_ripple_params *p, char *msg, size_t len);
/* number of ripple coefficients for n wheels: 2 harmonics n (a sine and a cosine per wheel and harmonic) */
BB_API int bb_ripple_coefficients(const bb_ripple_params *p, int n);
/* doubles of state for n wheels: samples seen, encoder and torque history, theta, its covariance */
BB_API size_t bb_ripple_state_size(const bb_ripple_params *p, int n);
/* the state before the first sample: no history, theta = 0, its covariance the prior */
BB_API void bb_ripple_reset(const bb_ripple_params *p, int n, double *s);
/* one sample of period h: the commanded torque tau_cmd (n), the new encoder readings enc (n),
 * the gyro (3, body frame), the observer's attitude R_b and body rate omega_b (3, body frame);
 * writes tau (n, to the plant) and out (BB_RIP_OUT_PER_WHEEL blocks of n: ripple torque, A_1, psi_1, A_2, psi_2); returns the
 * status bits (the state is unchanged unless 0) */
BB_API int bb_ripple_update(const bb_model *m, const bb_ripple_params *p, double *s, const double *tau_cmd,
                            const double *enc, const double gyro[3], const double R_b[9], const double omega_b[3],
                            double h, double *tau, double *out);

#endif
