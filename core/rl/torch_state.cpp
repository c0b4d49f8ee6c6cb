#include "rl/torch_state.h"

#include "rl/data_parallel.h"

#include "common/error.h"
#include "rl/model_file.h"
#include "rl/tensor_archive.h"

#include <cstring>
#include <map>
#include <set>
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

void setAdamLearningRate(torch::optim::Optimizer& optimizer, double lr) {
    for (auto& group : optimizer.param_groups()) static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
}

void broadcastModule(DataParallel& dp, torch::nn::Module& root) {
    std::vector<torch::Tensor> tensors;
    for (const auto& p : root.parameters()) tensors.push_back(p);
    for (const auto& b : root.buffers()) tensors.push_back(b);
    dp.broadcast(tensors);
}

namespace {
// The module tree's parameters and buffers by name: what a model file holds of it.
std::vector<std::pair<std::string, torch::Tensor>> moduleTensors(const torch::nn::Module& root) {
    std::vector<std::pair<std::string, torch::Tensor>> out;
    for (const auto& p : root.named_parameters(true)) out.emplace_back(p.key(), p.value());
    for (const auto& b : root.named_buffers(true)) out.emplace_back(b.key(), b.value());
    return out;
}

// What a checkpoint holds of an Adam optimiser: each parameter group's learning rate and each
// parameter's state (step, moments), by position in the groups.
void putAdam(TensorArchive& a, const std::string& name, torch::optim::Optimizer& opt) {
    int64_t index = 0;
    for (size_t g = 0; g < opt.param_groups().size(); ++g) {
        auto& group = opt.param_groups()[g];
        const auto& options = static_cast<const torch::optim::AdamOptions&>(group.options());
        a.put("opt/" + name + "/group" + std::to_string(g) + "/lr", torch::tensor({options.lr()}, torch::kFloat64));
        for (const auto& p : group.params()) {
            const auto it = opt.state().find(c10::guts::to_string(p.unsafeGetTensorImpl()));
            const std::string key = "opt/" + name + "/" + std::to_string(index++) + "/";
            if (it == opt.state().end()) continue;
            const auto& st = static_cast<const torch::optim::AdamParamState&>(*it->second);
            a.put(key + "step", torch::tensor({st.step()}, torch::kLong));
            a.put(key + "exp_avg", st.exp_avg());
            a.put(key + "exp_avg_sq", st.exp_avg_sq());
            if (st.max_exp_avg_sq().defined()) a.put(key + "max_exp_avg_sq", st.max_exp_avg_sq());
        }
    }
}

// A tensor of the archive that must have `like`'s shape and type, and finite values.
torch::Tensor matching(const TensorArchive& a, const std::string& name, const torch::Tensor& like, const std::string& path) {
    const torch::Tensor& t = a.get(name, path);
    if (t.sizes() != like.sizes() || t.scalar_type() != like.scalar_type())
        throw Error(path + ": corrupt model weights (tensor '" + name + "' has the wrong shape or type)");
    if (t.is_floating_point() && !torch::isfinite(t).all().item<bool>())
        throw Error(path + ": corrupt model weights (tensor '" + name + "' is not finite)");
    return t;
}

int64_t scalarOf(const TensorArchive& a, const std::string& name, const std::string& path) {
    return matching(a, name, torch::zeros({1}, torch::kLong), path).item<int64_t>();
}

void loadAdam(const TensorArchive& a, const std::string& name, torch::optim::Optimizer& opt, const std::string& path) {
    int64_t index = 0;
    for (size_t g = 0; g < opt.param_groups().size(); ++g) {
        auto& group = opt.param_groups()[g];
        const double lr = matching(a, "opt/" + name + "/group" + std::to_string(g) + "/lr", torch::zeros({1}, torch::kFloat64), path).item<double>();
        if (!(lr >= 0)) throw Error(path + ": corrupt optimiser state (negative learning rate)");
        static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
        for (const auto& p : group.params()) {
            const std::string key = "opt/" + name + "/" + std::to_string(index++) + "/";
            const std::string implKey = c10::guts::to_string(p.unsafeGetTensorImpl());
            if (!a.has(key + "step")) {
                opt.state().erase(implKey);
                continue;
            }
            auto st = std::make_unique<torch::optim::AdamParamState>();
            st->step(scalarOf(a, key + "step", path));
            st->exp_avg(matching(a, key + "exp_avg", p, path).to(p.device()).clone());
            st->exp_avg_sq(matching(a, key + "exp_avg_sq", p, path).to(p.device()).clone());
            if (a.has(key + "max_exp_avg_sq")) st->max_exp_avg_sq(matching(a, key + "max_exp_avg_sq", p, path).to(p.device()).clone());
            opt.state()[implKey] = std::move(st);
        }
    }
}

// Every tensor of the archive must be one that this agent has: nothing unknown or left over.
void requireKnownNames(const TensorArchive& a, const TorchState& s, bool checkpoint, const std::string& path) {
    std::set<std::string> known;
    for (const auto& [name, t] : moduleTensors(*s.root)) known.insert("module/" + name);
    for (const auto& [name, t] : a.tensors()) {
        if (known.count(name)) continue;
        const bool optimiserOrCounters = name.rfind("opt/", 0) == 0 || name == "updates" || name == "generator";
        if (!(checkpoint && optimiserOrCounters)) throw Error(path + ": corrupt model weights (unknown tensor '" + name + "')");
    }
}

// Formats 1 and 2: libtorch's serialised module (read behind format 2's checksum).
void loadTorchArchive(const std::string& path, const std::string& bytes, const Json& header, TorchState& s, torch::Device device,
                      bool weightsOnly) {
    // libtorch copies whatever tensor the archive holds into a parameter, of any shape: the
    // shapes are checked after loading, and the weights must be finite.
    std::vector<std::pair<std::string, torch::Tensor>> before;  // shapes and types only
    for (const auto& [name, t] : moduleTensors(*s.root)) before.emplace_back(name, torch::empty_like(t));
    std::istringstream body(bytes);
    torch::serialize::InputArchive archive;
    archive.load_from(body, device);
    s.root->load(archive);
    TensorArchive loaded;
    for (const auto& [name, t] : moduleTensors(*s.root)) loaded.put(name, t);
    for (const auto& [name, like] : before) (void)matching(loaded, name, like, path);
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
}

// Format 3: the tensor table. Nothing is copied into the agent until every tensor checks out.
void loadTensorArchive(const std::string& path, const std::string& bytes, const Json& header, TorchState& s, bool weightsOnly) {
    const TensorArchive a = TensorArchive::decode(bytes, path);
    const bool checkpoint = header.value("kind", "") == "checkpoint";
    requireKnownNames(a, s, checkpoint, path);
    std::vector<std::pair<torch::Tensor, torch::Tensor>> copies;
    for (const auto& [name, t] : moduleTensors(*s.root)) copies.emplace_back(t, matching(a, "module/" + name, t, path));
    if (checkpoint && !weightsOnly) {
        const int64_t updates = scalarOf(a, "updates", path);
        if (updates < 0) throw Error(path + ": corrupt checkpoint (negative update count)");
        const torch::Tensor& gen = a.get("generator", path);
        if (gen.scalar_type() != torch::kUInt8 || gen.dim() != 1 || gen.numel() != s.generator->get_state().numel())
            throw Error(path + ": corrupt checkpoint (generator state of the wrong size)");
        for (auto& [name, opt] : s.optimizers) loadAdam(a, name, *opt, path);
        *s.updates = updates;
        s.generator->set_state(gen);
    }
    torch::NoGradGuard ng;
    for (auto& [dst, src] : copies) dst.copy_(src);
}
} // namespace

void saveAgentFile(const std::string& path, const AgentConfig& config, const TorchState& s, const Json& extra, bool checkpoint) {
    TensorArchive a;
    for (const auto& [name, t] : moduleTensors(*s.root)) a.put("module/" + name, t);
    if (checkpoint) {
        for (const auto& [name, opt] : s.optimizers) putAdam(a, name, *opt);
        a.put("updates", torch::tensor({*s.updates}, torch::kLong));
        a.put("generator", s.generator->get_state());
    }
    writeModelFile(path, {{"kind", checkpoint ? "checkpoint" : "model"}, {"config", config.toJson()}, {"extra", extra}}, a.encode());
}

Json loadAgentFile(const ModelFile& file, const AgentConfig& config, TorchState& s, torch::Device device, bool weightsOnly) {
    const std::string& path = file.info.path;
    const std::string& archiveBytes = file.archive;
    const uint32_t version = file.info.formatVersion;
    const Json& header = file.info.header;
    const AgentConfig& fileConfig = file.info.agent;
    if (agentFamily(fileConfig.preset) != agentFamily(config.preset))
        throw Error(path + ": a " + fileConfig.preset + " model, expected a " + config.preset + " model");
    // The network shapes must match this agent's.
    for (const char* key : {"observation_size", "encoder", "encoder_channels", "feature_dim", "hidden_dim", "repr_dim"})
        if (fileConfig.toJson()[key] != config.toJson()[key])
            throw Error(path + ": model has " + key + " = " + fileConfig.toJson()[key].dump() + ", expected " +
                        config.toJson()[key].dump());
    try {
        if (version >= kFirstTensorTableVersion) loadTensorArchive(path, archiveBytes, header, s, weightsOnly);
        else loadTorchArchive(path, archiveBytes, header, s, device, weightsOnly);
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        // c10::Error, and TorchScript's own errors for a corrupt archive: the first line only.
        std::string why = e.what();
        why = why.substr(0, why.find('\n'));
        throw Error(path + ": truncated or corrupt model weights (" + why.substr(0, 160) + ")");
    }
    return file.info.extra;
}

// ---- TensorArchive (tensor_archive.h): here, to keep libtorch in few translation units ----


namespace {
constexpr uint32_t kMaxTensors = 1u << 16;
constexpr size_t kMaxNameBytes = 1024;
constexpr int kMaxRank = 8;

struct DType {
    uint8_t code;
    torch::ScalarType type;
    size_t bytes;
};
constexpr DType kTypes[] = {{0, torch::kFloat32, 4}, {1, torch::kInt64, 8}, {2, torch::kUInt8, 1}, {3, torch::kFloat64, 8}};

const DType* typeOf(torch::ScalarType t) {
    for (const auto& d : kTypes)
        if (d.type == t) return &d;
    return nullptr;
}

class Cursor {
public:
    Cursor(const std::string& bytes, const std::string& path) : m_bytes(bytes), m_path(path) {}
    const char* take(size_t n) {
        if (n > m_bytes.size() - m_at) throw Error(m_path + ": truncated or corrupt model weights (the tensor table ends early)");
        const char* p = m_bytes.data() + m_at;
        m_at += n;
        return p;
    }
    template <class T>
    T get() {
        T v;
        std::memcpy(&v, take(sizeof v), sizeof v);
        return v;
    }
    size_t left() const { return m_bytes.size() - m_at; }

private:
    const std::string& m_bytes;
    const std::string& m_path;
    size_t m_at = 0;
};

template <class T>
void append(std::string& out, T v) {
    out.append(reinterpret_cast<const char*>(&v), sizeof v);
}
} // namespace

void TensorArchive::put(const std::string& name, const torch::Tensor& t) {
    TEE_CHECK(typeOf(t.scalar_type()) != nullptr);
    TEE_CHECK(t.dim() <= kMaxRank);
    m_tensors[name] = t.detach().to(torch::kCPU).contiguous().clone();
}

const torch::Tensor& TensorArchive::get(const std::string& name, const std::string& path) const {
    const auto it = m_tensors.find(name);
    if (it == m_tensors.end()) throw Error(path + ": corrupt model weights (tensor '" + name + "' is missing)");
    return it->second;
}

std::string TensorArchive::encode() const {
    std::string out;
    append(out, uint32_t(m_tensors.size()));
    for (const auto& [name, t] : m_tensors) {
        append(out, uint16_t(name.size()));
        out += name;
        append(out, typeOf(t.scalar_type())->code);
        append(out, uint8_t(t.dim()));
        for (int64_t d : t.sizes()) append(out, d);
        out.append(static_cast<const char*>(t.data_ptr()), t.numel() * t.element_size());
    }
    return out;
}

TensorArchive TensorArchive::decode(const std::string& bytes, const std::string& path) {
    Cursor c(bytes, path);
    auto bad = [&](const std::string& what) { return Error(path + ": corrupt model weights (" + what + ")"); };
    const uint32_t count = c.get<uint32_t>();
    if (count > kMaxTensors) throw bad(std::to_string(count) + " tensors");
    TensorArchive a;
    for (uint32_t i = 0; i < count; ++i) {
        const uint16_t nameLen = c.get<uint16_t>();
        if (nameLen == 0 || nameLen > kMaxNameBytes) throw bad("a tensor name of " + std::to_string(nameLen) + " bytes");
        const std::string name(c.take(nameLen), nameLen);
        for (char ch : name)
            if (ch < 0x20 || ch > 0x7e) throw bad("tensor " + std::to_string(i) + " has a name that is not printable text");
        const uint8_t code = c.get<uint8_t>();
        const DType* type = nullptr;
        for (const auto& d : kTypes)
            if (d.code == code) type = &d;
        if (!type) throw bad("tensor '" + name + "' has unknown element type " + std::to_string(code));
        const uint8_t rank = c.get<uint8_t>();
        if (rank > kMaxRank) throw bad("tensor '" + name + "' has rank " + std::to_string(rank));
        std::vector<int64_t> dims(rank);
        size_t elements = 1;
        for (auto& d : dims) {
            d = c.get<int64_t>();
            // Bounded by what is left in the file before multiplying: no overflow, no huge allocation.
            if (d < 0 || uint64_t(d) > c.left()) throw bad("tensor '" + name + "' has a dimension of " + std::to_string(d));
            elements *= size_t(d);
            if (elements > c.left()) throw bad("tensor '" + name + "' is larger than the file");
        }
        const size_t n = elements * type->bytes;
        const char* data = c.take(n);
        torch::Tensor t = torch::empty(dims, torch::TensorOptions().dtype(type->type));
        if (n) std::memcpy(t.data_ptr(), data, n);
        if (!a.m_tensors.emplace(name, std::move(t)).second) throw bad("tensor '" + name + "' appears twice");
    }
    if (c.left() != 0) throw bad(std::to_string(c.left()) + " bytes after the last tensor");
    return a;
}

} // namespace teesim::rl
