// The baro sweep of ../shared/reference/README.md through nicil's C API from C++, written as CSV:
// a small RAII wrapper, one batch call over all 221 points (cold start each), and exceptions for errors.
// Build (see README "Linking"):
//   c++ -std=c++17 -O2 -I nicil-capi/include examples/cpp/baro.cpp -o baro_cpp
//       -L target/release -lnicil_capi -Wl,-rpath,target/release
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "nicil.h"

namespace nicil {

struct Error : std::runtime_error {
    int code;
    Error(int c) : std::runtime_error(nicil_last_error_message()), code(c) {}
};

inline void check(int rc) {
    if (rc != NICIL_OK) throw Error(rc);
}

class Library {
   public:
    Library() { check(nicil_new_default(&h_)); }
    explicit Library(const std::string &toml) { check(nicil_new_from_toml(toml.c_str(), &h_)); }
    ~Library() { nicil_free(h_); }
    Library(const Library &) = delete;
    Library &operator=(const Library &) = delete;

    std::size_t state_size() const { return nicil_state_size(h_); }

    // eta_* receive one value per point; states holds state_size() doubles per point.
    void update_batch(const std::vector<double> &rho, const std::vector<double> &T, const std::vector<double> &B,
                      std::vector<double> &states, std::vector<double> &eta_ohm, std::vector<double> &eta_hall,
                      std::vector<double> &eta_ambi) const {
        std::size_t n = rho.size();
        if (T.size() != n || B.size() != n) throw std::invalid_argument("rho, T and B differ in length");
        states.resize(n * state_size());
        eta_ohm.resize(n);
        eta_hall.resize(n);
        eta_ambi.resize(n);
        std::size_t failed = 0;
        check(nicil_update_batch(h_, n, rho.data(), T.data(), B.data(), states.data(), eta_ohm.data(),
                                 eta_hall.data(), eta_ambi.data(), nullptr, &failed));
    }

   private:
    NicilHandle *h_ = nullptr;
};

}  // namespace nicil

int main(int argc, char **argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: %s OUT.csv\n", argv[0]);
        return 2;
    }
    try {
        // A bad configuration is an exception carrying the library's message.
        try {
            nicil::Library bad("fdg = 1.5");
            std::fprintf(stderr, "expected a configuration error\n");
            return 1;
        } catch (const nicil::Error &e) {
            if (e.code != NICIL_ERR_CONFIG || std::string(e.what()).find("fdg") == std::string::npos) throw;
        }

        const double mu0 = 2.38095236, m_p = 1.67262158e-24;
        std::vector<double> rho, T, B;
        for (int i = 0; i <= 220; i++) {
            double r = std::pow(10.0, -22.0 + 0.1 * i);
            double nd = r / (mu0 * m_p);
            rho.push_back(r);
            T.push_back(10.0 * std::sqrt(1.0 + std::pow(nd / 1e11, 0.8)) * std::pow(1.0 + nd / 1e16, -0.3) *
                        std::pow(1.0 + nd / 1e21, 0.56667));
            B.push_back(1.43e-7 * std::sqrt(nd));
        }
        nicil::Library lib;
        std::vector<double> states(rho.size() * lib.state_size(), 0.0), eo, eh, ea;  // zeros: cold start
        lib.update_batch(rho, T, B, states, eo, eh, ea);

        std::FILE *f = std::fopen(argv[1], "w");
        if (!f) throw std::runtime_error(std::string("cannot write ") + argv[1]);
        std::fprintf(f, "rho,T,B,eta_ohm,eta_hall,eta_ambi\n");
        for (std::size_t i = 0; i < rho.size(); i++)
            std::fprintf(f, "%.17e,%.17e,%.17e,%.17e,%.17e,%.17e\n", rho[i], T[i], B[i], eo[i], eh[i], ea[i]);
        std::fclose(f);
    } catch (const std::exception &e) {
        std::fprintf(stderr, "error: %s\n", e.what());
        return 1;
    }
    return 0;
}
