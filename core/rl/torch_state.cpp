#include "rl/torch_state.h"

#include "rl/data_parallel.h"

#include "common/error.h"
#include "rl/model_file.h"

#include <sstream>

namespace teesim::rl {

torch::Tensor imagesToTensor(const uint8_t* bytes, int64_t n, int64_t side, torch::Device device) {
    auto t = torch::from_blob(const_cast<uint8_t*>(bytes), {n, 1, side, side}, torch::kUInt8);
    return t.to(device, torch::kFloat).div_(255.0);
}

void hardCopy(const torch::nn::Module& src, torch::nn::Module& dst) {
    torch::NoGradGuard ng;
    const auto sp = src.parameters(), dp = dst.parameters();
    TEE_CHECK_EQ(sp.size(), dp.size());
    for (size_t i = 0; i < sp.size(); ++i) dp[i].copy_(sp[i]);
    const auto sb = src.buffers(), db = dst.buffers();
    TEE_CHECK_EQ(sb.size(), db.size());
    for (size_t i = 0; i < sb.size(); ++i) db[i].copy_(sb[i]);
}

void averageInto(const std::vector<const torch::nn::Module*>& srcs, torch::nn::Module& dst) {
    TEE_CHECK(!srcs.empty());
    torch::NoGradGuard ng;
    auto mean = [&](std::vector<torch::Tensor> d, auto of) {
        std::vector<std::vector<torch::Tensor>> s;
        for (const auto* m : srcs) {
            s.push_back(of(*m));
            TEE_CHECK_EQ(s.back().size(), d.size());
        }
        for (size_t i = 0; i < d.size(); ++i) {
            if (!d[i].is_floating_point()) {
                d[i].copy_(s[0][i]);
                continue;
            }
            auto acc = torch::zeros_like(d[i], torch::kDouble);
            for (const auto& t : s) acc.add_(t[i].to(torch::kDouble));
            d[i].copy_(acc / double(s.size()));
        }
    };
    mean(dst.parameters(), [](const torch::nn::Module& m) { return m.parameters(); });
    mean(dst.buffers(), [](const torch::nn::Module& m) { return m.buffers(); });
}

void polyakUpdate(torch::nn::Module& src, torch::nn::Module& dst, double tau) {
    torch::NoGradGuard ng;
    const auto sp = src.parameters(), dp = dst.parameters();
    TEE_CHECK_EQ(sp.size(), dp.size());
    for (size_t i = 0; i < sp.size(); ++i) dp[i].mul_(1.0 - tau).add_(sp[i], tau);
}

void minimise(torch::optim::Optimizer& optimizer, const torch::Tensor& loss, DataParallel* dp) {
    optimizer.zero_grad();
    loss.backward();
    if (dp) dp->averageGradients(optimizer);
    optimizer.step();
}

void broadcastModule(DataParallel& dp, torch::nn::Module& root) {
    std::vector<torch::Tensor> tensors;
    for (const auto& p : root.parameters()) tensors.push_back(p);
    for (const auto& b : root.buffers()) tensors.push_back(b);
    dp.broadcast(tensors);
}

void saveAgentFile(const std::string& path, const CrlConfig& config, const TorchState& s, const Json& extra, bool checkpoint) {
    torch::serialize::OutputArchive archive;
    s.root->save(archive);
    if (checkpoint) {
        for (const auto& [name, opt] : s.optimizers) {
            torch::serialize::OutputArchive o;
            opt->save(o);
            archive.write(name, o);
        }
        archive.write("updates", torch::tensor({*s.updates}, torch::kLong));
        archive.write("generator", s.generator->get_state());
    }
    std::ostringstream body;
    archive.save_to(body);
    writeModelFile(path, {{"kind", checkpoint ? "checkpoint" : "model"}, {"config", config.toJson()}, {"extra", extra}}, body.str());
}

Json loadAgentFile(const std::string& path, const CrlConfig& config, TorchState& s, torch::Device device, bool weightsOnly) {
    std::string archiveBytes;
    const Json header = parseModelFile(path, &archiveBytes);
    const CrlConfig fileConfig = CrlConfig::fromJson(header["config"], path + ": config");
    if (agentFamily(fileConfig.preset) != agentFamily(config.preset))
        throw Error(path + ": a " + fileConfig.preset + " model, expected a " + config.preset + " model");
    // The network shapes must match this agent's.
    for (const char* key : {"observation_size", "encoder", "encoder_channels", "feature_dim", "hidden_dim", "repr_dim"})
        if (fileConfig.toJson()[key] != config.toJson()[key])
            throw Error(path + ": model has " + key + " = " + fileConfig.toJson()[key].dump() + ", expected " +
                        config.toJson()[key].dump());
    try {
        std::istringstream body(archiveBytes);
        torch::serialize::InputArchive archive;
        archive.load_from(body, device);
        s.root->load(archive);
        if (!weightsOnly && header.value("kind", "") == "checkpoint") {
            for (auto& [name, opt] : s.optimizers) {
                torch::serialize::InputArchive o;
                archive.read(name, o);
                opt->load(o);
            }
            torch::Tensor updates, gen;
            archive.read("updates", updates);
            archive.read("generator", gen);
            *s.updates = updates.item<int64_t>();
            s.generator->set_state(gen.to(torch::kCPU));
        }
    } catch (const c10::Error&) {
        throw Error(path + ": truncated or corrupt model weights");
    }
    return header.value("extra", Json::object());
}

} // namespace teesim::rl
