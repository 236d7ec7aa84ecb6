#include "node/transport.h"

#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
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

}  // namespace

absl::StatusOr<Transport> Transport::FromFiles(const std::string& cert, const std::string& key, const std::string& ca,
                                               bool daemon) {
  if (cert.empty() && key.empty() && ca.empty()) return Transport();
  if (cert.empty() != key.empty())
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together: give both or neither");
  if (ca.empty()) return absl::InvalidArgumentError("--tls-ca is needed with --tls-cert and --tls-key");
  if (daemon && cert.empty())
    return absl::InvalidArgumentError("--tls-ca needs --tls-cert and --tls-key on a daemon: its peers ask for them");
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

ChannelFactory Transport::Channels() const {
  if (!tls_) return TcpChannels();
  grpc::SslCredentialsOptions o;
  o.pem_root_certs = tls_->ca;
  o.pem_private_key = tls_->key;
  o.pem_cert_chain = tls_->cert;
  std::shared_ptr<grpc::ChannelCredentials> creds = grpc::SslCredentials(o);
  return [creds](const std::string& address) {
    return grpc::CreateCustomChannel(address, creds, ClusterChannelArgs());
  };
}

std::shared_ptr<grpc::ServerCredentials> Transport::ServerCredentials(ClientCerts client_certs) const {
  if (!tls_) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions o(client_certs == ClientCerts::kRequire
                                          ? GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY
                                          : GRPC_SSL_REQUEST_CLIENT_CERTIFICATE_AND_VERIFY);
  o.pem_root_certs = tls_->ca;
  o.pem_key_cert_pairs.push_back({tls_->key, tls_->cert});
  return grpc::SslServerCredentials(o);
}

std::string Transport::Hint(const grpc::Status& failed) const {
  if (failed.error_code() != grpc::StatusCode::UNAVAILABLE) return "";
  if (!tls_) return " (a port that uses TLS refuses plaintext: give --tls-ca, and --tls-cert/--tls-key for a node)";
  if (absl::StrContains(absl::AsciiStrToLower(failed.error_message()), "handshake") ||
      absl::StrContains(failed.error_message(), "Socket closed") ||
      absl::StrContains(failed.error_message(), "Connection reset"))
    return " (the TLS handshake failed: is that port using TLS with the same --tls-ca, and does it want a "
           "client certificate?)";
  return "";
}

absl::StatusOr<std::string> ReadToken(const std::string& file, const std::string& flag) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return absl::InvalidArgumentError(absl::StrCat(flag, " ", file, ": cannot read"));
  std::string line;
  std::getline(in, line);
  const std::string token(absl::StripTrailingAsciiWhitespace(line));
  if (token.empty()) return absl::InvalidArgumentError(absl::StrCat(flag, " ", file, ": no token on its first line"));
  return token;
}

bool SameToken(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;  // a token's length is no secret worth the trouble
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

}  // namespace treeray
