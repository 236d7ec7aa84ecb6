#include "cluster/transport.h"

#include <grpcpp/support/client_interceptor.h>

#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace treeray {
namespace {

absl::StatusOr<std::string> ReadPem(const std::string& path, const char* flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::InvalidArgumentError(absl::StrCat("--", flag, " ", path, ": cannot read"));
  std::stringstream s;
  s << in.rdbuf();
  if (s.str().find("-----BEGIN ") == std::string::npos)
    return absl::InvalidArgumentError(absl::StrCat("--", flag, " ", path, ": not a PEM file"));
  return s.str();
}

// Adds the bearer token to every call of a channel, streams included.
class TokenInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit TokenInterceptor(std::string value) : value_(std::move(value)) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA))
      methods->GetSendInitialMetadata()->insert({kTokenMetadata, value_});
    methods->Proceed();
  }

 private:
  const std::string value_;
};

class TokenInterceptorFactory final : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(std::string token) : value_("Bearer " + std::move(token)) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo*) override {
    return new TokenInterceptor(value_);
  }

 private:
  const std::string value_;
};

ChannelFactory ChannelsWith(std::shared_ptr<grpc::ChannelCredentials> creds,
                            const std::string& token) {
  return [creds, token](const std::string& address) {
    if (token.empty()) return grpc::CreateCustomChannel(address, creds, ClusterChannelArgs());
    std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>>
        interceptors;
    interceptors.push_back(std::make_unique<TokenInterceptorFactory>(token));
    return grpc::experimental::CreateCustomChannelWithInterceptors(
        address, creds, ClusterChannelArgs(), std::move(interceptors));
  };
}

}  // namespace

absl::StatusOr<Transport> Transport::FromFiles(const std::string& cert, const std::string& key,
                                               const std::string& ca, bool daemon) {
  if (cert.empty() && key.empty() && ca.empty()) return Transport();
  if (cert.empty() != key.empty())
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together: give both or neither");
  if (ca.empty())
    return absl::InvalidArgumentError("--tls-ca is needed with --tls-cert and --tls-key");
  if (daemon && cert.empty())
    return absl::InvalidArgumentError(
        "--tls-ca needs --tls-cert and --tls-key on a daemon: its peers ask for them");
  TlsPem pem;
  auto c = ReadPem(ca, "tls-ca");
  if (!c.ok()) return c.status();
  pem.ca = *std::move(c);
  if (!cert.empty()) {
    auto crt = ReadPem(cert, "tls-cert");
    if (!crt.ok()) return crt.status();
    auto k = ReadPem(key, "tls-key");
    if (!k.ok()) return k.status();
    pem.cert = *std::move(crt);
    pem.key = *std::move(k);
  }
  return Transport(std::move(pem));
}

ChannelFactory Transport::Channels(const std::string& token) const {
  if (!tls_) return ChannelsWith(grpc::InsecureChannelCredentials(), token);
  grpc::SslCredentialsOptions o;
  o.pem_root_certs = tls_->ca;
  o.pem_private_key = tls_->key;
  o.pem_cert_chain = tls_->cert;
  return ChannelsWith(grpc::SslCredentials(o), token);
}

std::shared_ptr<grpc::ServerCredentials> Transport::ServerCredentials(
    ClientCerts client_certs) const {
  if (!tls_) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions o(
      client_certs == ClientCerts::kRequire
          ? GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY
          : GRPC_SSL_REQUEST_CLIENT_CERTIFICATE_AND_VERIFY);
  o.pem_root_certs = tls_->ca;
  o.pem_key_cert_pairs.push_back({tls_->key, tls_->cert});
  return grpc::SslServerCredentials(o);
}

std::string Transport::Hint(const grpc::Status& failed) const {
  if (failed.error_code() != grpc::StatusCode::UNAVAILABLE) return "";
  if (!tls_)
    return " (a port that uses TLS refuses plaintext: give --tls-ca, and --tls-cert/--tls-key for "
           "a node)";
  if (absl::StrContains(absl::AsciiStrToLower(failed.error_message()), "handshake") ||
      absl::StrContains(failed.error_message(), "Socket closed") ||
      absl::StrContains(failed.error_message(), "Connection reset"))
    return " (the TLS handshake failed: is that port using TLS with the same --tls-ca, and does it "
           "want a "
           "client certificate?)";
  return "";
}

grpc::Status CheckCaller(const grpc::ServerContextBase& ctx, const std::string& token,
                         bool certificate_suffices, const std::string& what) {
  if (token.empty()) return grpc::Status::OK;
  if (certificate_suffices && ctx.auth_context() && ctx.auth_context()->IsPeerAuthenticated())
    return grpc::Status::OK;
  const auto& md = ctx.client_metadata();
  const auto it = md.find(kTokenMetadata);
  if (it == md.end())
    return grpc::Status(
        grpc::StatusCode::UNAUTHENTICATED,
        absl::StrCat("unauthenticated: no token was sent (--token-file or TREERAY_TOKEN) with ",
                     what));
  const absl::string_view given(it->second.data(), it->second.size());
  if (!absl::StartsWith(given, "Bearer ") || !SameToken(given.substr(7), token))
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        absl::StrCat("unauthenticated: wrong token with ", what));
  return grpc::Status::OK;
}

void AddClusterKey(grpc::ClientContext& ctx, uint64_t key) {
  ctx.AddMetadata(kClusterKeyMetadata, absl::StrCat(key));
}

grpc::Status CheckClusterKey(const grpc::ServerContextBase& ctx, uint64_t key,
                             const std::string& what) {
  if (key == 0)
    return grpc::Status(
        grpc::StatusCode::FAILED_PRECONDITION,
        absl::StrCat(what, ": this node has not registered with a coordinator yet"));
  const auto& md = ctx.client_metadata();
  const auto it = md.find(kClusterKeyMetadata);
  uint64_t given = 0;
  if (it == md.end() ||
      !absl::SimpleAtoi(absl::string_view(it->second.data(), it->second.size()), &given) ||
      given != key)
    return grpc::Status(
        grpc::StatusCode::PERMISSION_DENIED,
        absl::StrCat(what,
                     ": the call does not carry the key of the coordinator this node serves"));
  return grpc::Status::OK;
}

}  // namespace treeray
