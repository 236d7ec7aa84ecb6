#include "cluster/channels.h"

namespace treeray {

grpc::ChannelArguments ClusterChannelArgs() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessageBytes);
  return args;
}

ChannelFactory TcpChannels() {
  return [](const std::string& address) {
    return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(),
                                     ClusterChannelArgs());
  };
}

}  // namespace treeray
