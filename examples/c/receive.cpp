/*
 * receive.cpp: the C++ RAII wrapper (include/rlg_client.hpp) in use.
 * Receives COUNT messages (default 2000) from rlg/rate and prints what the
 * sequence tracker saw; a missing daemon is an rlg::Error.
 *
 *   c++ -std=c++17 -O2 -Iinclude examples/c/receive.cpp target/release/librlg_client_c.a \
 *       -lpthread -ldl -lm -lrt -o receive
 *   ./receive [COUNT [PREFIX]]
 */
#include <chrono>
#include <cstdio>
#include <cstdlib>

#include "rlg_client.hpp"

int main(int argc, char** argv) {
    const long count = argc > 1 ? std::atol(argv[1]) : 2000;
    const char* prefix = argc > 2 ? argv[2] : nullptr;
    try {
        rlg::Client client(prefix, "rlg-receive-cpp");
        long n = 0;
        while (n < count) {
            auto r = client.recv(std::chrono::seconds(2));
            if (!r) {
                std::fprintf(stderr, "receive: no message for 2 s\n");
                return 1;
            }
            if (r->verdict.kind != RLG_SEQ_KIND_DUPLICATE) n++;
        }
        const RlgStats st = client.stats();
        const auto a = client.angle();
        std::printf("received %llu gaps %llu duplicates %llu resets %llu publishers %u\n",
                    static_cast<unsigned long long>(st.messages),
                    static_cast<unsigned long long>(st.gaps),
                    static_cast<unsigned long long>(st.duplicates),
                    static_cast<unsigned long long>(st.resets), client.publishers());
        std::printf("angle %.9f %.9f %.9f rad\n", a[0], a[1], a[2]);
    } catch (const rlg::Error& e) {
        std::fprintf(stderr, "receive: %s\n", e.what());
        return e.status() == RLG_STATUS_NO_DAEMON ? 2 : 1;
    }
    return 0;
}
