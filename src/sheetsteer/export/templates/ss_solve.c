/* x = A^-1 b (A row-major n x n, overwritten), in b; Gaussian elimination with partial
 * pivoting.  A zero pivot gives a non-finite x. */
static void ss_solve(double *a, double *b, int n)
{
    int i, j, k;
    for (k = 0; k < n; ++k) {
        int piv = k;
        for (i = k + 1; i < n; ++i) {
            if (fabs(a[i * n + k]) > fabs(a[piv * n + k])) piv = i;
        }
        if (piv != k) {
            for (j = 0; j < n; ++j) {
                double s = a[k * n + j]; a[k * n + j] = a[piv * n + j];
                a[piv * n + j] = s;
            }
            { double s = b[k]; b[k] = b[piv]; b[piv] = s; }
        }
        for (i = k + 1; i < n; ++i) {
            double f = a[i * n + k] / a[k * n + k];
            for (j = k; j < n; ++j) a[i * n + j] -= f * a[k * n + j];
            b[i] -= f * b[k];
        }
    }
    for (i = n - 1; i >= 0; --i) {
        double s = b[i];
        for (j = i + 1; j < n; ++j) s -= a[i * n + j] * b[j];
        b[i] = s / a[i * n + i];
    }
}
