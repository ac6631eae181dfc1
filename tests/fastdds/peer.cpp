// glo_fastdds_peer: an independent Fast DDS 2.9 participant that talks to the GLo node suite the way a
// ROS 2 peer on rmw_fastrtps (ROS 2's default middleware) would, through the ROS 2 wire conventions
// alone: topic `rt/<ros name>`, type `pkg::msg::dds_::Name_` (IDL written by gen_idl.py from the
// .msg files, C++ by fastddsgen), XCDR1 little endian, the suite's QoS. The Python tests
// (tests/python/fastdds_peer.py builds it into target/fastdds and runs it) use it to prove that the
// RustDDS nodes interoperate with Fast DDS, as tests/python/test_dds_interop.py does with Cyclone.
//
// Subcommands (common options: --domain N, --duration S, --ready-file PATH, --defaults, --verbose):
//   read   --topic T [--topic T ...] [--type PoseStamped|StepMetrics|EdPositions] [--type-name NAME]
//          [--reliable|--best-effort] [--transient-local|--volatile] [--keep-all|--keep-last N]
//          One reader per topic; QoS by default that of the suite's step topics: reliable, transient
//          local, keep all. --type-name registers the type under another name (nothing matches then).
//   mavros --setpoint-topic T --pose-topic T [--origin-x X --origin-y Y | --origin-from T]
//          [--altitude Z] [--period-ms MS]
//          MAVROS with an ideal vehicle: reads PoseStamped setpoints (reliable, transient local, keep
//          all) and publishes every period (sensor QoS: best effort, volatile, keep last 5) the pose
//          at the last setpoint minus the origin, frame `map`, stamped with the wall clock, z =
//          altitude. --origin-from T: the origin is the first sample of T (step 0's pose); nothing
//          is published before it came.
//   watch  participants, writers and readers as discovery reports them.
//   Common: --name NAME (the participant's), --verbose (Fast DDS's info log).
//
// Every line on stdout is one JSON object (flushed at once); Fast DDS's log and ours go to stderr.
// Events: sample, matched, setpoint, origin, published, participant, writer, reader,
// incompatible_qos, sample_lost, sample_rejected, and at exit summary (counts); most carry "t",
// seconds since the peer started. Doubles are printed with %.17g so they round-trip exactly, always
// as JSON floats (150.0, -0.0; NaN and infinities as Python's json writes them).
//
// Discovery set-up (unless --defaults, which keeps Fast DDS's own): no built-in transports (no shared
// memory), one UDPv4 transport whitelisted to 127.0.0.1, and as initial peers 127.0.0.1 at the SPDP
// unicast ports of participant ids 0..=11 of the domain (7400 + 250 domain + 10 + 2 id), the slots
// RustDDS announces itself to on loopback; Linux `lo` has no multicast here. SIGINT and SIGTERM end
// the peer cleanly: its entities are deleted, so Fast DDS announces its departure.

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/log/StdoutErrConsumer.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include "geometry_msgs/msg/PoseStampedPubSubTypes.h"
#include "glo_msgs/msg/EdPositionsPubSubTypes.h"
#include "glo_msgs/msg/StepMetricsPubSubTypes.h"

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

using namespace eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::GUID_t;
using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;
using eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
using eprosima::fastrtps::rtps::ReaderDiscoveryInfo;
using eprosima::fastrtps::rtps::WriterDiscoveryInfo;
using PoseStamped = geometry_msgs::msg::dds_::PoseStamped_;

namespace {

constexpr int MAX_PARTICIPANT_INDEX = 11;  // RustDDS's SPDP_LOCALHOST_PEER_COUNT - 1
volatile std::sig_atomic_t g_stop = 0;
const auto g_start = std::chrono::steady_clock::now();

double since_start() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - g_start).count();
}

// --- JSON output -----------------------------------------------------------------------------------

std::string quote(const std::string& s) {
    std::string out = "\"";
    for (unsigned char c : s) {
        if (c == '"' || c == '\\') {
            out += '\\';
            out += static_cast<char>(c);
        } else if (c < 0x20) {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\u%04x", c);
            out += buf;
        } else {
            out += static_cast<char>(c);
        }
    }
    return out + "\"";
}

std::string num(double v) {
    if (std::isnan(v)) return "NaN";
    if (std::isinf(v)) return v > 0 ? "Infinity" : "-Infinity";
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    std::string out = buf;
    // A JSON float, never an integer: 150 -> 150.0, and -0.0 keeps its sign.
    if (out.find_first_of(".e") == std::string::npos) out += ".0";
    return out;
}
std::string num(bool v) { return v ? "true" : "false"; }
template <class I> std::string num(I v) { return std::to_string(v); }
std::string num(const std::string& v) { return quote(v); }
template <class T> std::string num(const std::vector<T>& v) {
    std::string out = "[";
    for (size_t i = 0; i < v.size(); ++i) out += (i ? "," : "") + num(static_cast<T>(v[i]));
    return out + "]";
}

// One JSON object, built field by field and printed as one line.
class Json {
public:
    explicit Json(const std::string& event) { add("event", event); }
    template <class V> Json& add(const std::string& key, const V& value) {
        body_ += (body_.empty() ? "" : ",") + quote(key) + ":" + num(value);
        return *this;
    }
    Json& raw(const std::string& key, const std::string& json) {
        body_ += "," + quote(key) + ":" + json;
        return *this;
    }
    void emit() const {
        static std::mutex mutex;
        std::lock_guard<std::mutex> lock(mutex);
        std::fputs(("{" + body_ + "}\n").c_str(), stdout);
        std::fflush(stdout);
    }
    std::string str() const { return "{" + body_ + "}"; }

private:
    std::string body_;
};

std::string guid_str(const GUID_t& guid) {
    std::ostringstream s;
    s << guid;
    return s.str();
}

// --- Messages as JSON ------------------------------------------------------------------------------

template <class H> void add_header(Json& j, const H& h) {
    j.add("sec", h.stamp().sec()).add("nanosec", h.stamp().nanosec()).add("frame_id", h.frame_id());
}

void add_fields(Json& j, const PoseStamped& m) {
    add_header(j, m.header());
    const auto& p = m.pose().position();
    const auto& q = m.pose().orientation();
    j.add("x", p.x()).add("y", p.y()).add("z", p.z());
    j.add("qx", q.x()).add("qy", q.y()).add("qz", q.z()).add("qw", q.w());
}

void add_fields(Json& j, const glo_msgs::msg::dds_::StepMetrics_& m) {
    add_header(j, m.header());
    j.add("mission", m.mission()).add("step", m.step()).add("ee_sys_bit_per_j", m.ee_sys_bit_per_j());
    j.add("ee_global_bit_per_j", m.ee_global_bit_per_j()).add("team_reward", m.team_reward());
    j.add("zeta_bit_per_j", m.zeta_bit_per_j()).add("rate_bps", m.rate_bps());
    j.add("ed_tx_power_w", m.ed_tx_power_w()).add("associated", m.associated()).add("decoded", m.decoded());
    j.add("reward", m.reward()).add("done", m.done()).add("gateway_up", m.gateway_up());
    j.add("collision", m.collision()).add("outside_area", m.outside_area()).add("position_lost", m.position_lost());
}

void add_fields(Json& j, const glo_msgs::msg::dds_::EdPositions_& m) {
    add_header(j, m.header());
    j.add("mission", m.mission());
    std::string pts = "[";
    for (size_t i = 0; i < m.positions().size(); ++i) {
        const auto& p = m.positions()[i];
        pts += (i ? ",[" : "[") + num(p.x()) + "," + num(p.y()) + "," + num(p.z()) + "]";
    }
    j.raw("positions", pts + "]");
}

// --- Options ---------------------------------------------------------------------------------------

struct Options {
    std::string command;
    std::map<std::string, std::vector<std::string>> values;
    std::set<std::string> flags;

    bool has(const std::string& k) const { return flags.count(k) || values.count(k); }
    std::vector<std::string> all(const std::string& k) const {
        auto it = values.find(k);
        return it == values.end() ? std::vector<std::string>{} : it->second;
    }
    std::string get(const std::string& k, const std::string& def = "") const {
        auto v = all(k);
        return v.empty() ? def : v.back();
    }
    double number(const std::string& k, double def) const { return has(k) ? std::stod(get(k)) : def; }
};

const std::set<std::string> FLAGS = {"--defaults", "--verbose", "--reliable", "--best-effort",
                                     "--transient-local", "--volatile", "--keep-all"};
const std::set<std::string> VALUES = {"--domain", "--duration", "--ready-file", "--topic", "--type", "--type-name",
                                      "--keep-last", "--setpoint-topic", "--pose-topic", "--origin-x", "--origin-y",
                                      "--origin-from", "--altitude", "--period-ms", "--name"};

Options parse(int argc, char** argv) {
    if (argc < 2) throw std::runtime_error("usage: glo_fastdds_peer read|mavros|watch [options] (see peer.cpp)");
    Options o;
    o.command = argv[1];
    if (o.command != "read" && o.command != "mavros" && o.command != "watch")
        throw std::runtime_error("unknown subcommand `" + o.command + "` (read, mavros, watch)");
    for (int i = 2; i < argc; ++i) {
        std::string a = argv[i];
        if (FLAGS.count(a)) {
            o.flags.insert(a);
        } else if (VALUES.count(a)) {
            if (i + 1 >= argc) throw std::runtime_error(a + " needs a value");
            o.values[a].push_back(argv[++i]);
        } else {
            throw std::runtime_error("unknown option `" + a + "`");
        }
    }
    return o;
}

// --- Participant -----------------------------------------------------------------------------------

struct Counts {
    std::map<std::string, int> n;  // e.g. "participant_discovered", "writer_removed"
    std::map<std::string, long> samples;
    std::mutex mutex;
    void bump(const std::string& k) { std::lock_guard<std::mutex> l(mutex); ++n[k]; }
    void sample(const std::string& topic) { std::lock_guard<std::mutex> l(mutex); ++samples[topic]; }
};
Counts g_counts;

// Prints what discovery finds (the `watch` subcommand's output; the other subcommands print it too).
class DiscoveryListener : public DomainParticipantListener {
public:
    void on_participant_discovery(DomainParticipant*, ParticipantDiscoveryInfo&& info) override {
        static const char* names[] = {"discovered", "changed_qos", "removed", "dropped"};
        std::string status = info.status <= 3 ? names[info.status] : "other";
        g_counts.bump("participant_" + status);
        Json("participant").add("status", status).add("guid", guid_str(info.info.m_guid))
            .add("name", std::string(info.info.m_participantName.c_str())).add("t", since_start()).emit();
    }
    void on_publisher_discovery(DomainParticipant* p, WriterDiscoveryInfo&& info) override {
        static const char* names[] = {"discovered", "changed_qos", "removed"};
        endpoint(p, "writer", info.status <= 2 ? names[info.status] : "other", info.info.guid(),
                 info.info.topicName().c_str(), info.info.typeName().c_str());
    }
    void on_subscriber_discovery(DomainParticipant* p, ReaderDiscoveryInfo&& info) override {
        static const char* names[] = {"discovered", "changed_qos", "removed"};
        endpoint(p, "reader", info.status <= 2 ? names[info.status] : "other", info.info.guid(),
                 info.info.topicName().c_str(), info.info.typeName().c_str());
    }

private:
    // Fast DDS reports this participant's own endpoints too: they are marked "local" and not counted.
    static void endpoint(DomainParticipant* p, const std::string& kind, const std::string& status, const GUID_t& guid,
                         const std::string& topic, const std::string& type) {
        const bool local = p->guid().guidPrefix == guid.guidPrefix;
        if (!local) g_counts.bump(kind + "_" + status);
        Json(kind).add("status", status).add("guid", guid_str(guid)).add("topic", topic).add("type", type)
            .add("local", local).add("t", since_start()).emit();
    }
};

class Peer {
public:
    Peer(const Options& o) : domain_(static_cast<int>(o.number("--domain", 0))) {
        DomainParticipantQos qos = PARTICIPANT_QOS_DEFAULT;
        qos.name(o.get("--name", "glo_fastdds_peer"));
        if (!o.has("--defaults")) {
            if (domain_ < 0 || 7400 + 250 * domain_ + 10 + 2 * MAX_PARTICIPANT_INDEX + 1 > 65535)
                throw std::runtime_error("domain " + std::to_string(domain_) + " has no valid RTPS ports");
            qos.transport().use_builtin_transports = false;
            auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
            udp->interfaceWhiteList.push_back("127.0.0.1");
            qos.transport().user_transports.push_back(udp);
            // Listening on 127.0.0.1 alone, and so on no multicast locator (Fast DDS adds its default
            // multicast one only when both metatraffic lists are empty); port 0: the participant
            // id's port, as by default (the first free id).
            Locator_t local;
            IPLocator::setIPv4(local, 127, 0, 0, 1);
            local.port = 0;
            qos.wire_protocol().builtin.metatrafficUnicastLocatorList.push_back(local);
            qos.wire_protocol().default_unicast_locator_list.push_back(local);
            for (int id = 0; id <= MAX_PARTICIPANT_INDEX; ++id) {
                Locator_t peer;
                IPLocator::setIPv4(peer, 127, 0, 0, 1);
                peer.port = static_cast<uint32_t>(7400 + 250 * domain_ + 10 + 2 * id);
                qos.wire_protocol().builtin.initialPeersList.push_back(peer);
            }
        }
        participant_ = DomainParticipantFactory::get_instance()->create_participant(
            domain_, qos, &discovery_, StatusMask::none());
        if (participant_ == nullptr) throw std::runtime_error("cannot create the participant");
        subscriber_ = participant_->create_subscriber(SUBSCRIBER_QOS_DEFAULT);
        publisher_ = participant_->create_publisher(PUBLISHER_QOS_DEFAULT);
        if (subscriber_ == nullptr || publisher_ == nullptr) throw std::runtime_error("cannot create subscriber/publisher");
        std::cerr << "glo_fastdds_peer: participant " << participant_->guid() << " on domain " << domain_
                  << (o.has("--defaults") ? " (Fast DDS defaults)" : " (loopback, unicast discovery)") << std::endl;
    }

    ~Peer() { close(); }

    // Deletes every entity, which announces their and the participant's departure; after it no
    // listener is called any more.
    void close() {
        if (participant_ == nullptr) return;
        participant_->delete_contained_entities();
        DomainParticipantFactory::get_instance()->delete_participant(participant_);
        participant_ = nullptr;
    }

    // The topic, with the type registered under `type_name` (the ROS 2 one unless overridden).
    Topic* topic(const std::string& name, TypeSupport type, const std::string& type_name) {
        if (!registered_.count(type_name)) {
            if (type.register_type(participant_, type_name) != ReturnCode_t::RETCODE_OK)
                throw std::runtime_error("cannot register type " + type_name);
            registered_.insert(type_name);
        }
        if (auto* t = dynamic_cast<Topic*>(participant_->lookup_topicdescription(name))) return t;
        Topic* t = participant_->create_topic(name, type_name, TOPIC_QOS_DEFAULT);
        if (t == nullptr) throw std::runtime_error("cannot create topic " + name);
        return t;
    }

    DomainParticipant* participant_ = nullptr;
    Subscriber* subscriber_ = nullptr;
    Publisher* publisher_ = nullptr;

private:
    int domain_;
    DiscoveryListener discovery_;
    std::set<std::string> registered_;
};

// --- Readers and writers ---------------------------------------------------------------------------

DataReaderQos reader_qos(const Options& o) {
    DataReaderQos q = DATAREADER_QOS_DEFAULT;
    q.reliability().kind = o.has("--best-effort") ? BEST_EFFORT_RELIABILITY_QOS : RELIABLE_RELIABILITY_QOS;
    q.durability().kind = o.has("--volatile") ? VOLATILE_DURABILITY_QOS : TRANSIENT_LOCAL_DURABILITY_QOS;
    if (o.has("--keep-last")) {
        q.history().kind = KEEP_LAST_HISTORY_QOS;
        q.history().depth = std::stoi(o.get("--keep-last"));
    } else {
        q.history().kind = KEEP_ALL_HISTORY_QOS;
    }
    return q;
}

// A DataReader of T on one topic that hands each valid sample to `on_sample` and prints its
// matching changes.
template <class T, class PubSub> class Reader : public DataReaderListener {
public:
    using Callback = std::function<void(const T&, const SampleInfo&)>;
    Reader(Peer& peer, const std::string& topic, const std::string& type_name, const DataReaderQos& qos, Callback cb)
        : topic_(topic), on_sample_(std::move(cb)) {
        TypeSupport type(new PubSub());
        Topic* t = peer.topic(topic, type, type_name.empty() ? type.get_type_name() : type_name);
        reader_ = peer.subscriber_->create_datareader(t, qos, this, StatusMask::all());
        if (reader_ == nullptr) throw std::runtime_error("cannot create a reader on " + topic);
    }

    void on_data_available(DataReader* r) override {
        T m;
        SampleInfo info;
        while (r->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
            if (info.valid_data) on_sample_(m, info);
        }
    }
    void on_subscription_matched(DataReader*, const SubscriptionMatchedStatus& s) override {
        Json("matched").add("topic", topic_).add("role", std::string("reader")).add("current", s.current_count)
            .add("total", s.total_count).add("t", since_start()).emit();
    }
    void on_requested_incompatible_qos(DataReader*, const RequestedIncompatibleQosStatus& s) override {
        Json("incompatible_qos").add("topic", topic_).add("policy_id", s.last_policy_id).add("total", s.total_count).emit();
    }
    void on_sample_lost(DataReader*, const SampleLostStatus& s) override {
        Json("sample_lost").add("topic", topic_).add("total", s.total_count).emit();
    }
    void on_sample_rejected(DataReader*, const SampleRejectedStatus& s) override {
        Json("sample_rejected").add("topic", topic_).add("total", s.total_count).add("reason", int(s.last_reason)).emit();
    }

private:
    std::string topic_;
    Callback on_sample_;
    DataReader* reader_ = nullptr;
};

class WriterListener : public DataWriterListener {
public:
    explicit WriterListener(std::string topic) : topic_(std::move(topic)) {}
    void on_publication_matched(DataWriter*, const PublicationMatchedStatus& s) override {
        Json("matched").add("topic", topic_).add("role", std::string("writer")).add("current", s.current_count)
            .add("total", s.total_count).add("t", since_start()).emit();
    }
    void on_offered_incompatible_qos(DataWriter*, const OfferedIncompatibleQosStatus& s) override {
        Json("incompatible_qos").add("topic", topic_).add("policy_id", s.last_policy_id).add("total", s.total_count).emit();
    }

private:
    std::string topic_;
};

// Prints a sample of any supported type as {"event": event, "topic": ..., fields..., "writer": guid, "t": ...}.
template <class T> void print_sample(const std::string& event, const std::string& topic, const T& m, const SampleInfo& info) {
    g_counts.sample(topic);
    Json j(event);
    j.add("topic", topic);
    add_fields(j, m);
    j.add("writer", guid_str(eprosima::fastrtps::rtps::iHandle2GUID(info.publication_handle))).add("t", since_start()).emit();
}

// --- Subcommands -----------------------------------------------------------------------------------

// Sleeps until --duration has passed or a signal came, calling `tick` every `period` seconds.
void run_until_done(const Options& o, double period, const std::function<void()>& tick) {
    const double duration = o.number("--duration", 0.0);
    auto next = std::chrono::steady_clock::now();
    while (!g_stop && (duration <= 0.0 || since_start() < duration)) {
        if (tick) tick();
        next += std::chrono::microseconds(static_cast<long>(period * 1e6));
        std::this_thread::sleep_until(next);
    }
}

template <class T, class PubSub> void add_readers(Peer& peer, const Options& o, std::vector<std::shared_ptr<void>>& keep) {
    for (const auto& topic : o.all("--topic")) {
        keep.push_back(std::make_shared<Reader<T, PubSub>>(peer, topic, o.get("--type-name"), reader_qos(o),
            [topic](const T& m, const SampleInfo& info) { print_sample("sample", topic, m, info); }));
    }
}

void touch(const std::string& path) {
    if (path.empty()) return;
    std::ofstream f(path);
    f << "ready\n";
}

int cmd_read(Peer& peer, const Options& o, std::vector<std::shared_ptr<void>>& keep) {
    if (o.all("--topic").empty()) throw std::runtime_error("read needs at least one --topic");
    const std::string type = o.get("--type", "PoseStamped");
    if (type == "PoseStamped") {
        add_readers<PoseStamped, geometry_msgs::msg::dds_::PoseStamped_PubSubType>(peer, o, keep);
    } else if (type == "StepMetrics") {
        add_readers<glo_msgs::msg::dds_::StepMetrics_, glo_msgs::msg::dds_::StepMetrics_PubSubType>(peer, o, keep);
    } else if (type == "EdPositions") {
        add_readers<glo_msgs::msg::dds_::EdPositions_, glo_msgs::msg::dds_::EdPositions_PubSubType>(peer, o, keep);
    } else {
        throw std::runtime_error("--type " + type + ": PoseStamped, StepMetrics or EdPositions");
    }
    touch(o.get("--ready-file"));
    run_until_done(o, 0.05, nullptr);
    return 0;
}

// MAVROS with an ideal vehicle: the vehicle is always at the last setpoint, published (local ENU
// about the vehicle's origin, as MAVROS's local_position/pose) every period with sensor QoS.
int cmd_mavros(Peer& peer, const Options& o, std::vector<std::shared_ptr<void>>& keep) {
    using PS = geometry_msgs::msg::dds_::PoseStamped_PubSubType;
    const std::string sp_topic = o.get("--setpoint-topic", "rt/uav0/mavros/setpoint_position/local");
    const std::string pose_topic = o.get("--pose-topic", "rt/uav0/mavros/local_position/pose");
    const std::string origin_from = o.get("--origin-from");
    const double altitude = o.number("--altitude", 150.0);
    const double period = o.number("--period-ms", 50.0) / 1000.0;

    std::mutex mutex;
    bool have_origin = origin_from.empty(), have_setpoint = false;
    double ox = o.number("--origin-x", 0.0), oy = o.number("--origin-y", 0.0), sx = 0.0, sy = 0.0;
    // The readers' callbacks use the locals above: the entities go first, however this returns.
    struct CloseFirst {
        Peer& peer;
        ~CloseFirst() { peer.close(); }
    } close_first{peer};

    DataReaderQos rq = DATAREADER_QOS_DEFAULT;
    rq.reliability().kind = RELIABLE_RELIABILITY_QOS;
    rq.durability().kind = TRANSIENT_LOCAL_DURABILITY_QOS;
    rq.history().kind = KEEP_ALL_HISTORY_QOS;
    keep.push_back(std::make_shared<Reader<PoseStamped, PS>>(peer, sp_topic, "", rq,
        [&](const PoseStamped& m, const SampleInfo& info) {
            print_sample("setpoint", sp_topic, m, info);
            std::lock_guard<std::mutex> l(mutex);
            sx = m.pose().position().x();
            sy = m.pose().position().y();
            have_setpoint = true;
        }));
    if (!origin_from.empty()) {
        keep.push_back(std::make_shared<Reader<PoseStamped, PS>>(peer, origin_from, "", rq,
            [&](const PoseStamped& m, const SampleInfo&) {
                std::lock_guard<std::mutex> l(mutex);
                if (have_origin) return;
                ox = m.pose().position().x();
                oy = m.pose().position().y();
                have_origin = true;
                Json("origin").add("topic", origin_from).add("sec", m.header().stamp().sec())
                    .add("nanosec", m.header().stamp().nanosec()).add("x", ox).add("y", oy).emit();
            }));
    }

    DataWriterQos wq = DATAWRITER_QOS_DEFAULT;  // sensor QoS (rmw_qos_profile_sensor_data)
    wq.reliability().kind = BEST_EFFORT_RELIABILITY_QOS;
    wq.durability().kind = VOLATILE_DURABILITY_QOS;
    wq.history().kind = KEEP_LAST_HISTORY_QOS;
    wq.history().depth = 5;
    auto wlistener = std::make_shared<WriterListener>(pose_topic);
    keep.push_back(wlistener);
    TypeSupport type(new PS());
    DataWriter* writer = peer.publisher_->create_datawriter(peer.topic(pose_topic, type, type.get_type_name()), wq,
                                                            wlistener.get(), StatusMask::all());
    if (writer == nullptr) throw std::runtime_error("cannot create a writer on " + pose_topic);
    touch(o.get("--ready-file"));

    bool published_any = false;
    double last_x = 0.0, last_y = 0.0;
    run_until_done(o, period, [&]() {
        double lx, ly, wx, wy;
        {
            std::lock_guard<std::mutex> l(mutex);
            if (!have_origin) return;  // as the Cyclone test: nothing before the origin is known
            lx = have_setpoint ? sx - ox : 0.0;
            ly = have_setpoint ? sy - oy : 0.0;
            wx = ox + lx;
            wy = oy + ly;
        }
        const auto now = std::chrono::system_clock::now().time_since_epoch();
        const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(now).count();
        PoseStamped m;
        m.header().stamp().sec(static_cast<int32_t>(ns / 1000000000));
        m.header().stamp().nanosec(static_cast<uint32_t>(ns % 1000000000));
        m.header().frame_id("map");
        m.pose().position().x(lx);
        m.pose().position().y(ly);
        m.pose().position().z(altitude);
        m.pose().orientation().w(1.0);
        writer->write(&m);
        g_counts.sample(pose_topic);
        if (!published_any || lx != last_x || ly != last_y) {
            Json("published").add("topic", pose_topic).add("x", lx).add("y", ly).add("z", altitude)
                .add("world_x", wx).add("world_y", wy).add("t", since_start()).emit();
            published_any = true;
            last_x = lx;
            last_y = ly;
        }
    });
    return 0;
}

int cmd_watch(const Options& o) {
    touch(o.get("--ready-file"));
    run_until_done(o, 0.05, nullptr);
    return 0;
}

void on_signal(int) { g_stop = 1; }

}  // namespace

int main(int argc, char** argv) {
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    Options o;
    try {
        o = parse(argc, argv);
    } catch (const std::exception& e) {
        std::cerr << "glo_fastdds_peer: " << e.what() << std::endl;
        return 2;
    }
    // Fast DDS logs to stdout by default: all of it goes to stderr, stdout is JSON only.
    Log::ClearConsumers();
    auto consumer = std::make_unique<StdoutErrConsumer>();
    consumer->stderr_threshold(Log::Kind::Info);
    Log::RegisterConsumer(std::move(consumer));
    Log::SetVerbosity(o.has("--verbose") ? Log::Kind::Info : Log::Kind::Warning);

    int rc = 0;
    {
        std::vector<std::shared_ptr<void>> keep;  // listeners: they outlive the entities (deleted in ~Peer)
        try {
            Peer peer(o);
            if (o.command == "read") rc = cmd_read(peer, o, keep);
            else if (o.command == "mavros") rc = cmd_mavros(peer, o, keep);
            else rc = cmd_watch(o);
        } catch (const std::exception& e) {
            std::cerr << "glo_fastdds_peer: " << e.what() << std::endl;
            rc = 1;
        }
    }
    Json s("summary");
    {
        std::lock_guard<std::mutex> l(g_counts.mutex);
        for (const auto& [k, v] : g_counts.n) s.add(k, v);
        std::string samples = "{";
        for (const auto& [k, v] : g_counts.samples) samples += (samples.size() > 1 ? "," : "") + quote(k) + ":" + num(v);
        s.raw("samples", samples + "}");
    }
    s.add("signal", bool(g_stop)).add("t", since_start()).emit();
    Log::Flush();
    return rc;
}
