// rlg_client.hpp: a C++17 RAII wrapper over rlg_client.h (the C ABI of
// rlg-client). rlg::Client opens rlg/rate in its constructor (throwing
// rlg::Error with the status and the library's message) and closes it in
// its destructor; recv() returns std::nullopt on timeout. Same rules as the
// C API: use a client on the thread that made it; receiving allocates
// nothing. Link librlg_client_c as for C.
#ifndef RLG_CLIENT_HPP
#define RLG_CLIENT_HPP

#include <array>
#include <chrono>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>

#include "rlg_client.h"

namespace rlg {

// A failed call: status() is the RLG_STATUS_* code, what() the message.
class Error : public std::runtime_error {
public:
    Error(RlgStatus status, const std::string& message)
        : std::runtime_error(message + " (" + rlg_status_str(status) + ")"), status_(status) {}
    RlgStatus status() const noexcept { return status_; }

private:
    RlgStatus status_;
};

// One received message and the sequence tracker's verdict on it.
struct Received {
    StrippedRate msg;
    RlgVerdict verdict;
};

class Client {
public:
    // prefix / node_name: nullptr for the defaults (see rlg_client_open);
    // buffer: 1..256 samples, 0 for 256.
    explicit Client(const char* prefix = nullptr, const char* node_name = nullptr,
                    uint32_t buffer = 0) {
        char err[1024] = {0};
        RlgStatus s = rlg_client_open(prefix, node_name, buffer, &c_, err, sizeof err);
        if (s != RLG_STATUS_OK) throw Error(s, err);
    }
    ~Client() { rlg_client_close(c_); }
    Client(const Client&) = delete;
    Client& operator=(const Client&) = delete;
    Client(Client&& o) noexcept : c_(o.c_) { o.c_ = nullptr; }
    Client& operator=(Client&& o) noexcept {
        if (this != &o) {
            rlg_client_close(c_);
            c_ = o.c_;
            o.c_ = nullptr;
        }
        return *this;
    }

    // The next message, waiting up to `timeout` (negative: forever);
    // std::nullopt when none came. A verdict RLG_SEQ_KIND_DUPLICATE is a
    // message seen before: skip it.
    template <class Rep, class Period>
    std::optional<Received> recv(std::chrono::duration<Rep, Period> timeout) {
        Received r{};
        const auto us = std::chrono::duration_cast<std::chrono::microseconds>(timeout).count();
        const RlgStatus s = rlg_client_recv(c_, static_cast<int64_t>(us), &r.msg, &r.verdict);
        if (s == RLG_STATUS_TIMEOUT) return std::nullopt;
        check(s);
        return r;
    }

    // Integrated case angle since the open, rad (x, y, z).
    std::array<double, 3> angle() const {
        std::array<double, 3> a{};
        check(rlg_client_angle(c_, a.data()));
        return a;
    }

    RlgStats stats() const {
        RlgStats st{};
        check(rlg_client_stats(c_, &st));
        return st;
    }

    uint32_t publishers() const {
        uint32_t n = 0;
        check(rlg_client_publishers(c_, &n));
        return n;
    }

    RlgClient* get() const noexcept { return c_; }

private:
    void check(RlgStatus s) const {
        if (s != RLG_STATUS_OK) throw Error(s, rlg_client_last_error(c_));
    }
    RlgClient* c_ = nullptr;
};

}  // namespace rlg

#endif  // RLG_CLIENT_HPP
