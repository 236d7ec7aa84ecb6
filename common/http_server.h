// A small embedded HTTP server (civetweb, from Debian) for what is read
// over HTTP: /metrics in Prometheus' text format on every daemon, and the
// coordinator's web view. GET only; handlers run on civetweb's threads and
// must be thread-safe. And a plain GET client, for the tests and probes.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <string>

#include "absl/status/statusor.h"

struct mg_context;
struct mg_connection;

namespace treeray {

struct HttpResponse {
  int status = 200;
  std::string content_type = "text/plain; charset=utf-8";
  std::string body;
};

class HttpServer {
 public:
  // `query`: what follows '?' in the URL (may be empty).
  using Handler = std::function<HttpResponse(const std::string& query)>;

  // Listens on `address` (HOST:PORT, or PORT or :PORT for 127.0.0.1 only;
  // port 0 = any free one) and serves each path of `routes` exactly; any
  // other path is 404. With a `token`, every request must give it in its
  // Authorization header (common/token.h), else 401.
  static absl::StatusOr<std::unique_ptr<HttpServer>> Start(const std::string& address,
                                                           std::map<std::string, Handler> routes,
                                                           std::string token = "");
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // HOST:PORT as bound.
  const std::string& address() const { return address_; }

 private:
  HttpServer() = default;
  static int Serve(::mg_connection* conn, void* self);

  mg_context* ctx_ = nullptr;
  std::map<std::string, Handler> routes_;
  std::string token_;
  std::string address_;
};

// GET http://HOST:PORT/path (with "Authorization: Bearer TOKEN" when a
// token is given); the status and body, or an error naming the address.
absl::StatusOr<HttpResponse> HttpGet(const std::string& address, const std::string& path,
                                     int timeout_ms = 5000, const std::string& token = "");

}  // namespace treeray
