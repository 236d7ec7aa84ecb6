// How a process reaches an address (a channel factory) and the channel
// arguments every channel and server of the cluster shares.
#pragma once

#include <grpcpp/grpcpp.h>

#include <functional>
#include <memory>
#include <string>

namespace treeray {

// How a process reaches an address: TCP for daemons, an in-process
// server's channel for the embedded renderer.
using ChannelFactory = std::function<std::shared_ptr<grpc::Channel>(const std::string& address)>;
ChannelFactory TcpChannels();
// Film tiles, image tiles and element batches can exceed gRPC's 4 MiB
// default; every channel and server of the cluster allows this much.
inline constexpr int kMaxMessageBytes = 64 << 20;
grpc::ChannelArguments ClusterChannelArgs();

}  // namespace treeray
