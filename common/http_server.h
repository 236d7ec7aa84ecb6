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

  // Listens on `address` (HOST:PORT; port 0 = any free one) and serves
  // each path of `routes` exactly; any other path is 404.
  static absl::StatusOr<std::unique_ptr<HttpServer>> Start(const std::string& address,
                                                           std::map<std::string, Handler> routes);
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
  std::string address_;
};

// GET http://HOST:PORT/path; the status and body, or an error naming the address.
absl::StatusOr<HttpResponse> HttpGet(const std::string& address, const std::string& path, int timeout_ms = 5000);

}  // namespace treeray
