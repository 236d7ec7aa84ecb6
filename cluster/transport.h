// How the cluster's gRPC ports and channels are secured: plaintext, or TLS
// from one certificate authority, where daemons present certificates to
// each other (mTLS) and a CLI may present none. One Transport serves a
// process's server and every channel it opens.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "cluster/channels.h"
#include "common/token.h"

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
  static absl::StatusOr<Transport> FromFiles(const std::string& cert, const std::string& key,
                                             const std::string& ca, bool daemon);

  bool secure() const { return tls_.has_value(); }
  // Channels whose every call carries `token` as a bearer token (none
  // when empty): what daemons use to reach each other.
  ChannelFactory Channels(const std::string& token = "") const;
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

// OK when the call may go on: no token is set, the caller showed a
// certificate from the cluster's CA and `certificate_suffices` (mTLS between
// daemons), or it sent "Bearer <token>". Else UNAUTHENTICATED naming `what`.
grpc::Status CheckCaller(const grpc::ServerContextBase& ctx, const std::string& token,
                         bool certificate_suffices, const std::string& what);

// The coordinator's random key, learnt by a node when it registers: the
// calls that change a slot's share (Configure, Place) carry it in this
// metadata, so that no stray or hostile call replaces a running share.
inline constexpr char kClusterKeyMetadata[] = "treeray-cluster-key";
void AddClusterKey(grpc::ClientContext& ctx, uint64_t key);
// OK when the call carries `key` (which is not 0: a node that has not
// registered takes no configuration); FAILED_PRECONDITION or
// PERMISSION_DENIED naming `what` otherwise.
grpc::Status CheckClusterKey(const grpc::ServerContextBase& ctx, uint64_t key,
                             const std::string& what);

}  // namespace treeray
