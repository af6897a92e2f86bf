"""The baro sweep of ../shared/reference/README.md with the nicil Python module, written as CSV.

    python examples/python/baro.py OUT.csv        (after `maturin develop` or `pip install` of nicil-py)
"""
import sys

import numpy as np

import nicil

MU0, M_P = 2.38095236, 1.67262158e-24


def main(path):
    i = np.arange(221)
    rho = 10.0 ** (-22.0 + 0.1 * i)
    n = rho / (MU0 * M_P)
    T = 10.0 * np.sqrt(1.0 + (n / 1e11) ** 0.8) * (1.0 + n / 1e16) ** -0.3 * (1.0 + n / 1e21) ** 0.56667
    B = 1.43e-7 * np.sqrt(n)
    eta_ohm, eta_hall, eta_ambi = nicil.eta(rho, T, B)  # one cold start per point, in parallel
    with open(path, "w") as f:
        f.write("rho,T,B,eta_ohm,eta_hall,eta_ambi\n")
        for row in zip(rho, T, B, eta_ohm, eta_hall, eta_ambi):
            f.write(",".join(repr(float(x)) for x in row) + "\n")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: baro.py OUT.csv")
    main(sys.argv[1])
