#include "common/http_server.h"

#include <civetweb.h>

#include <mutex>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/token.h"

namespace treeray {

namespace {

// HOST:PORT; a bare PORT or :PORT means loopback, so that nothing is
// served beyond this machine unless an address says so.
absl::StatusOr<std::pair<std::string, int>> SplitAddress(const std::string& address) {
  const size_t colon = address.rfind(':');
  const std::string host =
      colon == std::string::npos || colon == 0 ? "127.0.0.1" : address.substr(0, colon);
  int port = -1;
  if (!absl::SimpleAtoi(colon == std::string::npos ? address : address.substr(colon + 1), &port) ||
      port < 0 || port > 65535)
    return absl::InvalidArgumentError(
        absl::StrCat("http: '", address, "' is not HOST:PORT, :PORT or PORT"));
  return std::make_pair(host, port);
}

void InitOnce() {
  static std::once_flag once;
  std::call_once(once, [] { mg_init_library(0); });
}

}  // namespace

absl::StatusOr<std::unique_ptr<HttpServer>> HttpServer::Start(const std::string& address,
                                                              std::map<std::string, Handler> routes,
                                                              std::string token) {
  auto split = SplitAddress(address);
  if (!split.ok()) return split.status();
  InitOnce();
  std::unique_ptr<HttpServer> s(new HttpServer());
  s->routes_ = std::move(routes);
  s->token_ = std::move(token);
  const std::string ports = absl::StrCat(split->first, ":", split->second);
  // A handful of threads: these pages are read now and then, not served at scale.
  const char* options[] = {"listening_ports",    ports.c_str(), "num_threads", "4",
                           "request_timeout_ms", "10000",       nullptr};
  mg_callbacks callbacks{};
  // civetweb prints its own errors; ours say what failed.
  callbacks.log_message = [](const ::mg_connection*, const char*) { return 1; };
  s->ctx_ = mg_start(&callbacks, nullptr, options);
  if (s->ctx_ == nullptr)
    return absl::UnavailableError(absl::StrCat("http: cannot listen on ", address));
  for (const auto& [path, handler] : s->routes_)
    mg_set_request_handler(s->ctx_, path.c_str(), &HttpServer::Serve, s.get());
  mg_server_port bound[1];
  if (mg_get_server_ports(s->ctx_, 1, bound) < 1)
    return absl::InternalError(absl::StrCat("http: no port bound for ", address));
  s->address_ = absl::StrCat(split->first, ":", bound[0].port);
  return s;
}

HttpServer::~HttpServer() {
  if (ctx_ != nullptr) mg_stop(ctx_);
}

int HttpServer::Serve(::mg_connection* conn, void* self) {
  auto* server = static_cast<HttpServer*>(self);
  const mg_request_info* info = mg_get_request_info(conn);
  HttpResponse r;
  const std::string method = info->request_method ? info->request_method : "";
  auto route = server->routes_.find(info->local_uri ? info->local_uri : "");
  const char* authorization = mg_get_header(conn, "Authorization");
  const bool authorized =
      server->token_.empty() ||
      (authorization != nullptr && AuthorizationCarries(authorization, server->token_));
  if (!authorized) {
    r = {401, "text/plain; charset=utf-8",
         "unauthorized: give the cluster's token (Authorization: Bearer TOKEN)\n"};
  } else if (method != "GET" && method != "HEAD") {
    r = {405, "text/plain; charset=utf-8", "only GET is served here\n"};
  } else if (route == server->routes_.end()) {
    r = {404, "text/plain; charset=utf-8", "not found\n"};
  } else {
    r = route->second(info->query_string ? info->query_string : "");
  }
  const char* reason = r.status == 200   ? "OK"
                       : r.status == 404 ? "Not Found"
                       : r.status == 403 ? "Forbidden"
                       : r.status == 401 ? "Unauthorized"
                                         : "Error";
  // A browser asks its user for the token (as the password) on a 401.
  const char* challenge =
      r.status == 401 ? "WWW-Authenticate: Basic realm=\"treeray\", charset=\"UTF-8\"\r\n" : "";
  mg_printf(
      conn,
      "HTTP/1.1 %d %s\r\nContent-Type: %s\r\nContent-Length: %zu\r\nCache-Control: no-store\r\n"
      "X-Content-Type-Options: nosniff\r\n%sConnection: close\r\n\r\n",
      r.status, reason, r.content_type.c_str(), r.body.size(), challenge);
  if (method != "HEAD") mg_write(conn, r.body.data(), r.body.size());
  return r.status;
}

absl::StatusOr<HttpResponse> HttpGet(const std::string& address, const std::string& path,
                                     int timeout_ms, const std::string& token) {
  auto split = SplitAddress(address);
  if (!split.ok()) return split.status();
  InitOnce();
  char err[256] = {};
  mg_connection* c = mg_connect_client(split->first.c_str(), split->second, 0, err, sizeof err);
  if (c == nullptr)
    return absl::UnavailableError(absl::StrCat("http://", address, path, ": ", err));
  const std::string authorization =
      token.empty() ? "" : absl::StrCat("Authorization: Bearer ", token, "\r\n");
  mg_printf(c, "GET %s HTTP/1.0\r\nHost: %s\r\n%s\r\n", path.c_str(), address.c_str(),
            authorization.c_str());
  if (mg_get_response(c, err, sizeof err, timeout_ms) < 0) {
    mg_close_connection(c);
    return absl::UnavailableError(absl::StrCat("http://", address, path, ": ", err));
  }
  HttpResponse r;
  const mg_response_info* info = mg_get_response_info(c);
  r.status = info->status_code;
  for (int i = 0; i < info->num_headers; ++i)
    if (std::string(info->http_headers[i].name) == "Content-Type")
      r.content_type = info->http_headers[i].value;
  char buf[16384];
  for (int n; (n = mg_read(c, buf, sizeof buf)) > 0;) r.body.append(buf, static_cast<size_t>(n));
  mg_close_connection(c);
  return r;
}

}  // namespace treeray
