/* Small dense-matrix helpers of the kernels that linearise the model core (the EKF of
 * observer/csrc, the trajectory planner of controller/csrc): row-major, n x m sizes passed in.
 * Static inline, so that every kernel and native FMU compiles its own copy of the one source. */
#ifndef BALLBOT_MATN_H
#define BALLBOT_MATN_H

#include <math.h>
#include <string.h>

static inline void hat(const double w[3], double W[9])
{
    W[0] = 0.0;
    W[1] = -w[2];
    W[2] = w[1];
    W[3] = w[2];
    W[4] = 0.0;
    W[5] = -w[0];
    W[6] = -w[1];
    W[7] = w[0];
    W[8] = 0.0;
}

/* C = op(A) op(B) for 3 x 3 A, B; ta, tb: the operand is used transposed; C may alias A or B */
static inline void mul3t(const double A[9], int ta, const double B[9], int tb, double C[9])
{
    double r[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            const int a0 = ta ? i : 3 * i, a1 = ta ? 3 + i : 3 * i + 1, a2 = ta ? 6 + i : 3 * i + 2;
            const int b0 = tb ? 3 * j : j, b1 = tb ? 3 * j + 1 : 3 + j, b2 = tb ? 3 * j + 2 : 6 + j;
            r[3 * i + j] = A[a0] * B[b0] + A[a1] * B[b1] + A[a2] * B[b2];
        }
    memcpy(C, r, sizeof r);
}

static inline void mul3(const double A[9], const double B[9], double C[9]) { mul3t(A, 0, B, 0, C); }

/* C (n x m) = op(A) op(B), op(A) n x k; ta, tb: the operand is stored transposed */
static inline void mul(const double *A, int ta, const double *B, int tb, int n, int k, int m, double *C)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < m; j++) {
            double s = 0.0;
            for (int l = 0; l < k; l++) s += (ta ? A[l * n + i] : A[i * k + l]) * (tb ? B[j * k + l] : B[l * m + j]);
            C[i * m + j] = s;
        }
}

/* lower Cholesky factor L of the symmetric n x n A (L L^T = A); 0 if A is not positive definite */
static inline int cholesky(const double *A, int n, double *L)
{
    memset(L, 0, sizeof(double) * (size_t)(n * n));
    for (int j = 0; j < n; j++) {
        double d = A[j * n + j];
        for (int l = 0; l < j; l++) d -= L[j * n + l] * L[j * n + l];
        if (!(d > 0.0) || !isfinite(d)) return 0;
        L[j * n + j] = sqrt(d);
        for (int i = j + 1; i < n; i++) {
            double s = A[i * n + j];
            for (int l = 0; l < j; l++) s -= L[i * n + l] * L[j * n + l];
            L[i * n + j] = s / L[j * n + j];
        }
    }
    return 1;
}

/* B (n x r) <- (L L^T)^-1 B */
static inline void chol_solve(const double *L, int n, double *B, int r)
{
    for (int c = 0; c < r; c++) {
        for (int i = 0; i < n; i++) {
            double s = B[i * r + c];
            for (int l = 0; l < i; l++) s -= L[i * n + l] * B[l * r + c];
            B[i * r + c] = s / L[i * n + i];
        }
        for (int i = n - 1; i >= 0; i--) {
            double s = B[i * r + c];
            for (int l = i + 1; l < n; l++) s -= L[l * n + i] * B[l * r + c];
            B[i * r + c] = s / L[i * n + i];
        }
    }
}

static inline void symmetrize(double *P, int n)
{
    for (int i = 0; i < n; i++)
        for (int j = i + 1; j < n; j++) P[i * n + j] = P[j * n + i] = 0.5 * (P[i * n + j] + P[j * n + i]);
}

#endif
