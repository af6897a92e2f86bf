/* The baro sweep of ../shared/reference/README.md through nicil's C API, written as CSV.
 *   rho = 10^(-22 + 0.1 i), i = 0..220;  T = T_M(rho);  B = B_U(rho);  one cold start per row.
 * Build (see README "Linking"):
 *   cc -O2 -I nicil-capi/include examples/c/baro.c -o baro_c target/release/libnicil_capi.a -lpthread -ldl -lm
 * Run: ./baro_c OUT.csv */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nicil.h"

static const double MU0 = 2.38095236, M_P = 1.67262158e-24;

static int fail(const char *what, int rc) {
    fprintf(stderr, "%s: error %d (%s): %s\n", what, rc, nicil_error_string(rc), nicil_last_error_message());
    return 1;
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s OUT.csv\n", argv[0]);
        return 2;
    }
    NicilHandle *h = NULL;
    int rc = nicil_new_default(&h);
    if (rc != NICIL_OK) return fail("nicil_new_default", rc);
    size_t n = nicil_state_size(h);
    double *state = calloc(n, sizeof(double));

    /* An invalid input is a code and a message, never a crash. */
    NicilEta eta;
    rc = nicil_update(h, 0.0, 10.0, 1e-3, state, n, &eta, NULL);
    if (rc != NICIL_ERR_INVALID_INPUT || strstr(nicil_last_error_message(), "rho = 0") == NULL) {
        fprintf(stderr, "expected an invalid-input error for rho = 0, got %d: %s\n", rc, nicil_last_error_message());
        return 1;
    }

    FILE *f = fopen(argv[1], "w");
    if (!f) {
        perror(argv[1]);
        return 1;
    }
    fprintf(f, "rho,T,B,eta_ohm,eta_hall,eta_ambi\n");
    for (int i = 0; i <= 220; i++) {
        double rho = pow(10.0, -22.0 + 0.1 * i);
        double nd = rho / (MU0 * M_P);
        double T = 10.0 * sqrt(1.0 + pow(nd / 1e11, 0.8)) * pow(1.0 + nd / 1e16, -0.3) * pow(1.0 + nd / 1e21, 0.56667);
        double B = 1.43e-7 * sqrt(nd);
        memset(state, 0, n * sizeof(double)); /* cold start, as the reference tables */
        NicilOutput out;
        rc = nicil_update(h, rho, T, B, state, n, &eta, &out);
        if (rc != NICIL_OK) return fail("nicil_update", rc);
        fprintf(f, "%.17e,%.17e,%.17e,%.17e,%.17e,%.17e\n", rho, T, B, eta.ohm, eta.hall, eta.ambi);
    }
    fclose(f);

    NicilTimesteps dt;
    rc = nicil_timesteps(h, &eta, 1e14, &dt);
    if (rc != NICIL_OK) return fail("nicil_timesteps", rc);
    free(state);
    nicil_free(h);
    return 0;
}
