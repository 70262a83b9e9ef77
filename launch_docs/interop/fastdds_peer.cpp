// Drive the local planner from a Fast DDS peer: the DDS under ROS 2's default RMW (rmw_fastrtps_cpp, Humble
// and Jazzy).
//
// A wire-compatibility check against eProsima Fast DDS itself, the library a default ROS 2 install runs.
// The node's own tests only ever meet RustDDS. This program speaks ROS 2 topics as rmw_fastrtps does:
// - DDS topic `rt/<name>` of type `<pkg>::msg::dds_::<Type>_`;
// - plain little-endian CDR (XCDR1);
// - ROS's QoS: a best-effort scan, reliable odometry, /tf and plan, a reliable transient-local /tf_static.
// It publishes a 360-beam scan in free space, odometry, /tf, a latched /tf_static and a 2 m straight plan.
// It reads `cmd_vel` with ROS's default reliable QoS and passes when the commands arrive at 10 +- 1 Hz, never
// exceed 0.5 m/s and point toward the goal.
//
// Every message is written and read as raw CDR bytes through one generic type support (`RawType`).
// This needs no generated code, so building the program takes only the Fast DDS library:
//
//     apt-get install libfastrtps-dev          # Debian 12: Fast DDS 2.9
//     g++ -std=c++17 -O1 launch_docs/interop/fastdds_peer.cpp -lfastrtps -lfastcdr -o fastdds_peer
//     ROS_DOMAIN_ID=42 ROS_LOCALHOST_ONLY=1 local_planner &
//     ROS_DOMAIN_ID=42 ROS_LOCALHOST_ONLY=1 ./fastdds_peer [seconds]
//
// With ROS_LOCALHOST_ONLY=1 it uses UDP on 127.0.0.1 only, as rmw_fastrtps does. Exit status: 0 on pass, 1 on
// fail (with the reason).

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <thread>
#include <vector>

using namespace eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::InstanceHandle_t;
using eprosima::fastrtps::rtps::SerializedPayload_t;

namespace {

// One sample: its serialized form, starting with the 4-byte encapsulation header.
struct Bytes {
    std::vector<uint8_t> b;
};

// Type support that hands the bytes through unchanged; DDS matches topics by type *name*, so one class
// serves every ROS type.
class RawType : public TopicDataType {
public:
    explicit RawType(const std::string& name) {
        setName(name.c_str());
        m_typeSize = 64 * 1024;
        m_isGetKeyDefined = false;
    }
    bool serialize(void* data, SerializedPayload_t* payload) override {
        const auto& b = static_cast<Bytes*>(data)->b;
        if (b.size() > payload->max_size) return false;
        std::memcpy(payload->data, b.data(), b.size());
        payload->length = static_cast<uint32_t>(b.size());
        payload->encapsulation = CDR_LE;
        return true;
    }
    bool deserialize(SerializedPayload_t* payload, void* data) override {
        static_cast<Bytes*>(data)->b.assign(payload->data, payload->data + payload->length);
        return true;
    }
    std::function<uint32_t()> getSerializedSizeProvider(void* data) override {
        auto n = static_cast<uint32_t>(static_cast<Bytes*>(data)->b.size());
        return [n] { return n; };
    }
    void* createData() override { return new Bytes(); }
    void deleteData(void* data) override { delete static_cast<Bytes*>(data); }
    bool getKey(void*, InstanceHandle_t*, bool) override { return false; }
};

// Little-endian CDR writer; alignment counts from the end of the encapsulation header, as CDR requires.
struct Cdr {
    Bytes out{{0x00, 0x01, 0x00, 0x00}};  // CDR_LE, options 0
    void align(size_t n) {
        while ((out.b.size() - 4) % n) out.b.push_back(0);
    }
    template <class T>
    void put(T v) {
        align(sizeof(T));
        auto* p = reinterpret_cast<const uint8_t*>(&v);
        out.b.insert(out.b.end(), p, p + sizeof(T));
    }
    void str(const std::string& s) {
        put<uint32_t>(static_cast<uint32_t>(s.size() + 1));
        out.b.insert(out.b.end(), s.begin(), s.end());
        out.b.push_back(0);
    }
    void header(double t, const std::string& frame) {  // std_msgs/Header
        put<int32_t>(static_cast<int32_t>(t));
        put<uint32_t>(static_cast<uint32_t>((t - std::floor(t)) * 1e9));
        str(frame);
    }
    void pose(double x, double y) {  // geometry_msgs/Pose (or Transform): point/vector, identity quaternion
        for (double v : {x, y, 0.0, 0.0, 0.0, 0.0, 1.0}) put<double>(v);
    }
};

double now_s() {
    using namespace std::chrono;
    return duration_cast<duration<double>>(system_clock::now().time_since_epoch()).count();
}

struct Peer {
    DomainParticipant* dp = nullptr;
    Publisher* pub = nullptr;
    Subscriber* sub = nullptr;

    Topic* topic(const std::string& name, const std::string& type) {
        TypeSupport ts(new RawType(type));
        ts.register_type(dp);
        return dp->create_topic("rt/" + name, type, TOPIC_QOS_DEFAULT);
    }
    DataWriter* writer(const std::string& name, const std::string& type, bool reliable, bool latched, int depth) {
        DataWriterQos q = DATAWRITER_QOS_DEFAULT;
        q.reliability().kind = reliable ? RELIABLE_RELIABILITY_QOS : BEST_EFFORT_RELIABILITY_QOS;
        q.durability().kind = latched ? TRANSIENT_LOCAL_DURABILITY_QOS : VOLATILE_DURABILITY_QOS;
        q.history().kind = KEEP_LAST_HISTORY_QOS;
        q.history().depth = depth;
        return pub->create_datawriter(topic(name, type), q);
    }
};

std::string ros(const char* pkg, const char* type) { return std::string(pkg) + "::msg::dds_::" + type + "_"; }

}  // namespace

int main(int argc, char** argv) {
    const char* dom = std::getenv("ROS_DOMAIN_ID");
    const int domain = dom ? std::atoi(dom) : 0;
    const double secs = argc > 1 ? std::atof(argv[1]) : 8.0;
    const char* lo = std::getenv("ROS_LOCALHOST_ONLY");

    DomainParticipantQos pq = PARTICIPANT_QOS_DEFAULT;
    pq.name("fastdds_peer");
    if (lo && std::string(lo) == "1") {  // as rmw_fastrtps: UDPv4 on loopback only, no shared memory
        auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
        udp->interfaceWhiteList.emplace_back("127.0.0.1");
        pq.transport().use_builtin_transports = false;
        pq.transport().user_transports.push_back(udp);
    }
    Peer p;
    p.dp = DomainParticipantFactory::get_instance()->create_participant(domain, pq);
    if (!p.dp) {
        std::fprintf(stderr, "FAIL: cannot create a Fast DDS participant on domain %d\n", domain);
        return 1;
    }
    p.pub = p.dp->create_publisher(PUBLISHER_QOS_DEFAULT);
    p.sub = p.dp->create_subscriber(SUBSCRIBER_QOS_DEFAULT);

    auto* scan_w = p.writer("scan", ros("sensor_msgs", "LaserScan"), false, false, 5);
    auto* odom_w = p.writer("odom", ros("nav_msgs", "Odometry"), true, false, 10);
    auto* tf_w = p.writer("tf", ros("tf2_msgs", "TFMessage"), true, false, 100);
    auto* tf_static_w = p.writer("tf_static", ros("tf2_msgs", "TFMessage"), true, true, 1);
    auto* plan_w = p.writer("plan", ros("nav_msgs", "Path"), true, false, 1);
    DataReaderQos rq = DATAREADER_QOS_DEFAULT;
    rq.reliability().kind = RELIABLE_RELIABILITY_QOS;
    rq.history().kind = KEEP_LAST_HISTORY_QOS;
    rq.history().depth = 10;
    auto* cmd_r = p.sub->create_datareader(p.topic("cmd_vel", ros("geometry_msgs", "Twist")), rq);
    if (!scan_w || !odom_w || !tf_w || !tf_static_w || !plan_w || !cmd_r) {
        std::fprintf(stderr, "FAIL: creating the endpoints failed\n");
        return 1;
    }

    auto tf_msg = [](double t, std::vector<std::tuple<std::string, std::string, double>> tfs) {
        Cdr c;
        c.put<uint32_t>(static_cast<uint32_t>(tfs.size()));
        for (auto& [parent, child, x] : tfs) {
            c.header(t, parent);
            c.str(child);
            c.pose(x, 0.0);
        }
        return c.out;
    };
    {  // latched, before the node starts: it arrives as a late joiner gets it
        Bytes b = tf_msg(now_s(), {{"base_link", "laser", 0.0}});
        tf_static_w->write(&b);
    }
    Bytes plan;
    {
        Cdr c;
        c.header(now_s(), "map");
        c.put<uint32_t>(41);
        for (int i = 0; i < 41; ++i) {
            c.header(now_s(), "map");
            c.pose(0.05 * i, 0.0);
        }
        plan = c.out;
    }

    struct Cmd {
        double t, vx, vy;
    };
    std::vector<Cmd> cmds;
    const double t_end = now_s() + secs;
    for (int k = 0; now_s() < t_end; ++k) {
        const double now = now_s();
        if (k % 10 == 0) plan_w->write(&plan);  // once a second: `plan` is volatile
        {
            Cdr c;
            c.header(now, "laser");
            const int n = 360;
            const float inc = static_cast<float>(2.0 * M_PI / n);
            for (float v : {static_cast<float>(-M_PI), static_cast<float>(M_PI) - inc, inc, 0.0f, 0.1f, 0.1f, 12.0f})
                c.put<float>(v);
            c.put<uint32_t>(n);
            for (int i = 0; i < n; ++i) c.put<float>(5.0f);
            c.put<uint32_t>(0);  // no intensities
            scan_w->write(&c.out);
        }
        {
            Cdr c;
            c.header(now, "odom");
            c.str("base_link");
            c.pose(0.0, 0.0);
            for (int i = 0; i < 36; ++i) c.put<double>(0.0);
            for (int i = 0; i < 6; ++i) c.put<double>(0.0);
            for (int i = 0; i < 36; ++i) c.put<double>(0.0);
            odom_w->write(&c.out);
        }
        {
            Bytes b = tf_msg(now, {{"map", "odom", 0.0}, {"odom", "base_link", 0.0}});
            tf_w->write(&b);
        }
        while (now_s() < now + 0.1) {
            Bytes s;
            SampleInfo info;
            while (cmd_r->take_next_sample(&s, &info) == ReturnCode_t::RETCODE_OK) {
                if (!info.valid_data || s.b.size() < 4 + 6 * 8) continue;
                double v[2];
                std::memcpy(v, s.b.data() + 4, sizeof v);  // linear.x, linear.y
                cmds.push_back({now_s(), v[0], v[1]});
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(5));
        }
    }

    std::vector<Cmd> driving;
    for (auto& c : cmds)
        if (std::fabs(c.vx) + std::fabs(c.vy) > 1e-6) driving.push_back(c);
    int rc = 1;
    if (driving.size() < 10) {
        std::printf("FAIL: %zu cmd_vel received, %zu non-zero; is the node on domain %d?\n", cmds.size(), driving.size(),
                    domain);
    } else {
        const double span = driving.back().t - driving.front().t;
        const double rate = span > 0 ? (driving.size() - 1) / span : 0.0;
        double vmax = 0.0;
        size_t toward = 0;
        for (auto& c : driving) {
            vmax = std::max(vmax, std::hypot(c.vx, c.vy));
            toward += c.vx > 0;
        }
        const double frac = static_cast<double>(toward) / driving.size();
        std::printf("fastdds peer: %zu driving cmd_vel over %.1f s = %.2f Hz, max speed %.3f m/s, %.0f%% toward the goal (+x)\n",
                    driving.size(), span, rate, vmax, 100 * frac);
        const bool ok = rate >= 9.0 && rate <= 11.0 && vmax <= 0.5 + 1e-6 && frac >= 0.9;
        std::printf(ok ? "PASS\n" : "FAIL\n");
        rc = ok ? 0 : 1;
    }
    p.dp->delete_contained_entities();
    DomainParticipantFactory::get_instance()->delete_participant(p.dp);
    return rc;
}
