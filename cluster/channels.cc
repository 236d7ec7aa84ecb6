#include "cluster/channels.h"

namespace treeray {

grpc::ChannelArguments ClusterChannelArgs() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessageBytes);
  // Without BDP probing a stream's flow-control window stays at its
  // default (64 KB), so what a node buffers for a placement stream or a
  // ray link is bounded and the placement window of --memory holds
  // (a placement's root buffered ~10 MB more with it; ray throughput on
  // 7 daemons was the same: tests/bench/README.md).
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  return args;
}

ChannelFactory TcpChannels() {
  return [](const std::string& address) {
    return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(),
                                     ClusterChannelArgs());
  };
}

}  // namespace treeray
