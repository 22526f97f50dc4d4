/* Several sheets through one exported controller, each from its own measured start.
 *
 * Build it beside an export (`sheetsteer export c --out ctl`):
 *   cc -std=c99 -O2 -Ictl sheets_loop.c ctl/sheetsteer_controller.c ctl/sheetsteer_model.c \
 *      -lm -o sheets_loop
 *
 * The plant is a stand-in for the rig: the rigid steerable-nips plant of
 * sheetsteer_model.h (ss_rigid_twist, ss_plant_rates_into), integrated by RK4 under the
 * held command, its state read back as the measurement.  On a rig, read_sensors and the
 * plant are the board's I/O.  One sample of the second sheet carries a NaN position, as a
 * glitching sensor would: the controller treats it as missing and says so.
 * Output: one line per sheet (its start, its end, the modes it ran, the bad samples).
 */
#include <math.h>
#include <stdio.h>

#include "sheetsteer_controller.h"

#define RATE_HZ 2000.0
#define SUBSTEPS 4
#define SHEET_S 6.0 /* time each sheet is given [s] */
#define N_SHEETS 4

/* the sheets as they arrive: x, y [mm], skew [deg] */
static const double arrivals[N_SHEETS][3] = {
    {-10.0, 10.0, 4.0}, {12.0, -7.0, -3.5}, {5.0, 9.0, -4.1}, {-18.0, -4.0, 2.5}};

/* RK4 of the rigid plant under the held command u, over h in n steps */
static void plant_advance(double *z, const double *u, double h, int n, double r, double b)
{
    double zs[SS_N_STATE], k[4][SS_N_STATE], *stage;
    const double hs = h / n, w[4] = {0.0, 0.5, 0.5, 1.0};
    int s, j, i;
    for (s = 0; s < n; ++s) {
        for (j = 0; j < 4; ++j) {
            for (i = 0; i < SS_N_STATE; ++i) zs[i] = z[i] + (j ? w[j] * hs * k[j - 1][i] : 0.0);
            stage = k[j];
            ss_plant_rates_into(zs, (double *)u, ss_rigid_twist(zs, r, b), stage);
        }
        for (i = 0; i < SS_N_STATE; ++i) {
            z[i] += hs / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
        }
    }
}

/* the measurement: x, y, phi, the wheel speeds, the steering angles */
static void read_sensors(const double *z, double meas[SHEETSTEER_N_MEAS])
{
    static const int slot[SHEETSTEER_N_MEAS] = {0, 1, 2, 5, 6, 7, 8};
    int i;
    for (i = 0; i < SHEETSTEER_N_MEAS; ++i) meas[i] = z[slot[i]];
}

int main(void)
{
    const double T = 1.0 / RATE_HZ, deg = 3.141592653589793 / 180.0;
    sheetsteer_params par;
    sheetsteer_controller ctl;
    int s;
    sheetsteer_params_default(&par); /* the exported scenario's values */
    if (sheetsteer_init(&ctl, &par) != SHEETSTEER_OK) {
        fprintf(stderr, "bad parameter %s: %s\n", sheetsteer_bad_param(&ctl),
                sheetsteer_bad_rule(&ctl));
        return 1;
    }
    for (s = 0; s < N_SHEETS; ++s) {
        double z[SS_N_STATE] = {0.0}, meas[SHEETSTEER_N_MEAS], u[SHEETSTEER_N_CMD];
        const double t0 = s * SHEET_S; /* the paper path's clock runs on */
        long k, n = (long)(SHEET_S * RATE_HZ), bad = 0;
        int mode = 0, st, n_seq = 0, i;
        char seq[64][3];
        z[0] = arrivals[s][0];
        z[1] = arrivals[s][1];
        z[2] = arrivals[s][2] * deg;
        /* the sheet is in the nips: its reference from its own measured pose */
        read_sensors(z, meas);
        st = sheetsteer_begin_sheet(&ctl, t0, meas);
        if (st != SHEETSTEER_OK) {
            printf("sheet %d refused (status %d)\n", s + 1, st);
            continue;
        }
        for (k = 0; k < n; ++k) {
            read_sensors(z, meas);
            if (s == 1 && k == 100) meas[0] = NAN; /* a glitch */
            st = sheetsteer_step(&ctl, t0 + k * T, meas, u, &mode);
            if (st == SHEETSTEER_BAD_MEASUREMENT) ++bad;
            if (st == SHEETSTEER_SAFE_STOP || st == SHEETSTEER_MAX_JUMPS ||
                st == SHEETSTEER_ZENO) {
                printf("sheet %d stopped at t = %g s (status %d)\n", s + 1, t0 + k * T, st);
                break;
            }
            if ((n_seq == 0 || mode != seq[n_seq - 1][1] - '0') && n_seq < 64) {
                seq[n_seq][0] = 'q'; seq[n_seq][1] = (char)('0' + mode); seq[n_seq][2] = '\0';
                ++n_seq;
            }
            plant_advance(z, u, T, SUBSTEPS, par.r_mm, par.b_mm);
        }
        printf("sheet %d start %g %g %g end %.6f %.6f %.6f bad %ld modes", s + 1,
               arrivals[s][0], arrivals[s][1], arrivals[s][2], z[0], z[1], z[2] / deg, bad);
        for (i = 0; i < n_seq; ++i) printf(" %s", seq[i]);
        printf("\n");
    }
    return 0;
}
