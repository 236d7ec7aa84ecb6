// How the cluster's gRPC ports and channels are secured: plaintext, or TLS
// from one certificate authority, where daemons present certificates to
// each other (mTLS) and a CLI may present none. One Transport serves a
// process's server and every channel it opens.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"
#include "node/node_host.h"

namespace treeray {

// PEM texts, not paths.
struct TlsPem {
  std::string cert, key;  // this process's own; empty for a CLI without one
  std::string ca;         // the authority every peer's certificate must come from
};

// Whether a server asks its clients for certificates.
enum class ClientCerts {
  kRequire,       // node ports: only daemons of the cluster talk to them
  kVerifyIfGiven  // the coordinator: daemons present one, a CLI need not
};

class Transport {
 public:
  Transport() = default;  // plaintext
  explicit Transport(TlsPem tls) : tls_(std::move(tls)) {}
  // From files; all three or none for a daemon, the CA alone (with a
  // certificate and key or without) for a client. Errors name the flag.
  static absl::StatusOr<Transport> FromFiles(const std::string& cert, const std::string& key, const std::string& ca,
                                             bool daemon);

  bool secure() const { return tls_.has_value(); }
  ChannelFactory Channels() const;
  std::shared_ptr<grpc::ServerCredentials> ServerCredentials(ClientCerts client_certs) const;
  // Added to a failed call's message where the cause may be TLS on one
  // side only: " (...)" naming TLS, or empty.
  std::string Hint(const grpc::Status& failed) const;

 private:
  std::optional<TlsPem> tls_;
};

// The bearer token a client sends and the coordinator checks, in the
// "authorization" metadata.
inline constexpr char kTokenMetadata[] = "authorization";
// The token from FILE (its first line, without trailing white space);
// errors name `flag`.
absl::StatusOr<std::string> ReadToken(const std::string& file, const std::string& flag);
// Equal, in time that does not depend on where they differ.
bool SameToken(std::string_view a, std::string_view b);

}  // namespace treeray
