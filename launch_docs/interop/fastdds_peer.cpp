// Drive the local planner from a Fast DDS peer: the DDS under ROS 2's default RMW (rmw_fastrtps_cpp, Humble
// and Jazzy).
//
// A wire-compatibility check against eProsima Fast DDS itself, the library a default ROS 2 install runs.
// The node's own tests only ever meet RustDDS. This program speaks ROS 2 topics as rmw_fastrtps does:
// - DDS topic `rt/<name>` of type `<pkg>::msg::dds_::<Type>_`;
// - plain little-endian CDR (XCDR1);
// - ROS's QoS: a best-effort scan, reliable odometry, /tf and plan, a reliable transient-local /tf_static.
// It publishes a 360-beam scan in free space, odometry, /tf, a latched /tf_static and a 2 m straight plan.
// It reads `cmd_vel` with ROS's default reliable QoS. Two scenarios:
// - `drive [seconds]` (default): pass when the commands arrive at 10 +- 1 Hz, never exceed 0.5 m/s and point
//   toward the goal; the robot stays put.
// - `follow_path`: what Nav2's bt_navigator and `ros2 param` do. Services are laid out as rmw_fastrtps lays them
//   out: `rq/<name>Request` / `rr/<name>Reply`, no payload header, and the client's reply-reader GUID as the
//   request's related sample identity. Read two parameters through `get_parameters`. Send a `follow_path`
//   goal (Jazzy layout) and move a simulated robot by the commands until the goal SUCCEEDS. Send a second
//   goal, cancel it, and pass when it ends CANCELED and the commands drop to zero.
//
// Every message is written and read as raw CDR bytes through one generic type support (`RawType`).
// This needs no generated code, so building the program takes only the Fast DDS library:
//
//     apt-get install libfastrtps-dev          # Debian 12: Fast DDS 2.9
//     g++ -std=c++17 -O1 launch_docs/interop/fastdds_peer.cpp -lfastrtps -lfastcdr -o fastdds_peer
//     ROS_DOMAIN_ID=42 ROS_LOCALHOST_ONLY=1 local_planner &
//     ROS_DOMAIN_ID=42 ROS_LOCALHOST_ONLY=1 ./fastdds_peer [drive [seconds] | follow_path]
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
#include <array>
#include <tuple>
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

    // `dds_name` is the DDS topic name (`rt/scan`, `rq/…Request`); a topic created twice is looked up.
    Topic* topic(const std::string& dds_name, const std::string& type) {
        TypeSupport ts(new RawType(type));
        ts.register_type(dp);
        if (auto* t = dp->find_topic(dds_name, Duration_t(0, 0))) return t;
        return dp->create_topic(dds_name, type, TOPIC_QOS_DEFAULT);
    }
    DataWriter* writer_topic(const std::string& dds_name, const std::string& type, bool reliable, bool latched,
                             int depth) {
        DataWriterQos q = DATAWRITER_QOS_DEFAULT;
        q.reliability().kind = reliable ? RELIABLE_RELIABILITY_QOS : BEST_EFFORT_RELIABILITY_QOS;
        q.durability().kind = latched ? TRANSIENT_LOCAL_DURABILITY_QOS : VOLATILE_DURABILITY_QOS;
        q.history().kind = KEEP_LAST_HISTORY_QOS;
        q.history().depth = depth;
        return pub->create_datawriter(topic(dds_name, type), q);
    }
    DataWriter* writer(const std::string& name, const std::string& type, bool reliable, bool latched, int depth) {
        return writer_topic("rt/" + name, type, reliable, latched, depth);
    }
    // ROS's default reader QoS: reliable, volatile, keep last (deep enough to keep every reply or feedback).
    // `latched`: transient local, as rcl_action's status subscription.
    DataReader* reader(const std::string& dds_name, const std::string& type, int depth = 100, bool latched = false) {
        DataReaderQos q = DATAREADER_QOS_DEFAULT;
        q.reliability().kind = RELIABLE_RELIABILITY_QOS;
        if (latched) q.durability().kind = TRANSIENT_LOCAL_DURABILITY_QOS;
        q.history().kind = KEEP_LAST_HISTORY_QOS;
        q.history().depth = depth;
        return sub->create_datareader(topic(dds_name, type), q);
    }
};

std::string ros(const char* pkg, const char* type) { return std::string(pkg) + "::msg::dds_::" + type + "_"; }
std::string ros_if(const char* pkg, const char* kind, const char* type) {
    return std::string(pkg) + "::" + kind + "::dds_::" + type + "_";
}

// Little-endian CDR reader over a sample (skips the encapsulation header); `ok` turns false on a short sample.
struct CdrIn {
    const std::vector<uint8_t>& b;
    size_t pos = 4;
    bool ok = true;
    void align(size_t n) {
        while ((pos - 4) % n) ++pos;
    }
    template <class T>
    T get() {
        align(sizeof(T));
        T v{};
        if (pos + sizeof(T) > b.size()) {
            ok = false;
            return v;
        }
        std::memcpy(&v, b.data() + pos, sizeof(T));
        pos += sizeof(T);
        return v;
    }
    std::string str() {
        auto n = get<uint32_t>();
        if (!ok || n == 0 || pos + n > b.size()) {
            ok = false;
            return {};
        }
        std::string s(reinterpret_cast<const char*>(b.data() + pos), n - 1);
        pos += n;
        return s;
    }
};

// The robot's side of the wire: scan, odometry and TF at 10 Hz, `cmd_vel` read back. With `moving`, a holonomic
// robot follows the last command (map = odom, laser at the base origin); without, it stays at the origin.
struct World {
    DataWriter *scan_w, *odom_w, *tf_w, *tf_static_w, *plan_w;
    DataReader* cmd_r;
    bool moving;
    double x = 0, y = 0, vx = 0, vy = 0;
    struct Cmd {
        double t, vx, vy;
    };
    std::vector<Cmd> cmds;

    static Bytes tf_msg(double t, const std::vector<std::tuple<std::string, std::string, double, double>>& tfs) {
        Cdr c;
        c.put<uint32_t>(static_cast<uint32_t>(tfs.size()));
        for (auto& [parent, child, x, y] : tfs) {
            c.header(t, parent);
            c.str(child);
            c.pose(x, y);
        }
        return c.out;
    }

    World(Peer& p, bool moving_) : moving(moving_) {
        scan_w = p.writer("scan", ros("sensor_msgs", "LaserScan"), false, false, 5);
        odom_w = p.writer("odom", ros("nav_msgs", "Odometry"), true, false, 10);
        tf_w = p.writer("tf", ros("tf2_msgs", "TFMessage"), true, false, 100);
        tf_static_w = p.writer("tf_static", ros("tf2_msgs", "TFMessage"), true, true, 1);
        plan_w = p.writer("plan", ros("nav_msgs", "Path"), true, false, 1);
        cmd_r = p.reader("rt/cmd_vel", ros("geometry_msgs", "Twist"));
        if (!scan_w || !odom_w || !tf_w || !tf_static_w || !plan_w || !cmd_r) fail("creating the topic endpoints failed");
        // Latched, before the node starts: it arrives as a late joiner gets it.
        Bytes b = tf_msg(now_s(), {{"base_link", "laser", 0.0, 0.0}});
        tf_static_w->write(&b);
    }

    [[noreturn]] static void fail(const std::string& why) {
        std::printf("FAIL: %s\n", why.c_str());
        std::fflush(stdout);
        std::_Exit(1);
    }

    void publish(double now) {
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
            c.pose(x, y);
            for (int i = 0; i < 36; ++i) c.put<double>(0.0);
            for (double v : {vx, vy, 0.0, 0.0, 0.0, 0.0}) c.put<double>(v);
            for (int i = 0; i < 36; ++i) c.put<double>(0.0);
            odom_w->write(&c.out);
        }
        Bytes b = tf_msg(now, {{"map", "odom", 0.0, 0.0}, {"odom", "base_link", x, y}});
        tf_w->write(&b);
    }

    // Publish at 10 Hz and collect commands for `secs`, or until `until()` holds; true if it did.
    template <class F, class G>
    bool run(double secs, F until, G on_tick) {
        const double t_end = now_s() + secs;
        double last = now_s();
        for (int k = 0; now_s() < t_end; ++k) {
            const double now = now_s();
            on_tick(k);
            publish(now);
            while (now_s() < now + 0.1) {
                Bytes s;
                SampleInfo info;
                while (cmd_r->take_next_sample(&s, &info) == ReturnCode_t::RETCODE_OK) {
                    if (!info.valid_data) continue;
                    CdrIn in{s.b};
                    const double cx = in.get<double>(), cy = in.get<double>();
                    if (!in.ok) continue;
                    cmds.push_back({now_s(), cx, cy});
                    if (moving) vx = cx, vy = cy;
                }
                const double t = now_s();
                if (moving) x += vx * (t - last), y += vy * (t - last);
                last = t;
                if (until()) return true;
                std::this_thread::sleep_for(std::chrono::milliseconds(5));
            }
        }
        return false;
    }
    bool run(double secs) {
        return run(secs, [] { return false; }, [](int) {});
    }
};

Bytes straight_plan(double x0, double x1) {
    Cdr c;
    const double t = now_s();
    c.header(t, "map");
    c.put<uint32_t>(41);
    for (int i = 0; i < 41; ++i) {
        c.header(t, "map");
        c.pose(x0 + (x1 - x0) * i / 40.0, 0.0);
    }
    return c.out;
}

// A ROS 2 service client laid out as rmw_fastrtps_cpp lays one out: request topic `rq/<name>Request`, reply
// topic `rr/<name>Reply`, no header in the payload. The request carries the client's reply-reader GUID as
// its related sample identity; the server answers with a related sample identity that names the request
// (its sequence number, and that reader's or the request writer's GUID).
struct ServiceClient {
    std::string name;
    DataWriter* w;
    DataReader* r;
    ServiceClient(Peer& p, const std::string& name_, const std::string& request_type, const std::string& reply_type)
        : name(name_) {
        w = p.writer_topic("rq/" + name + "Request", request_type, true, false, 10);
        r = p.reader("rr/" + name + "Reply", reply_type);
        if (!w || !r) World::fail("creating the endpoints of " + name + " failed");
    }
    bool matched() {
        PublicationMatchedStatus pm;
        SubscriptionMatchedStatus sm;
        w->get_publication_matched_status(pm);
        r->get_subscription_matched_status(sm);
        return pm.current_count > 0 && sm.current_count > 0;
    }
    eprosima::fastrtps::rtps::SampleIdentity send(Bytes& request) {
        eprosima::fastrtps::rtps::WriteParams wp;
        wp.related_sample_identity().writer_guid(r->guid());
        if (!w->write(&request, wp)) World::fail("writing a request to " + name + " failed");
        return wp.sample_identity();
    }
    // The reply to `id`, if it has arrived.
    bool reply(const eprosima::fastrtps::rtps::SampleIdentity& id, Bytes& out) {
        SampleInfo info;
        while (r->take_next_sample(&out, &info) == ReturnCode_t::RETCODE_OK) {
            const auto& rel = info.related_sample_identity;
            if (info.valid_data && rel.sequence_number() == id.sequence_number() &&
                (rel.writer_guid() == r->guid() || rel.writer_guid() == id.writer_guid()))
                return true;
        }
        return false;
    }
    // Send `request` and wait (publishing the world) for its reply.
    Bytes call(World& world, Bytes request, double timeout = 5.0) {
        auto id = send(request);
        Bytes out;
        if (!world.run(timeout, [&] { return reply(id, out); }, [](int) {}))
            World::fail("no reply from " + name + " within " + std::to_string(timeout) + " s");
        return out;
    }
};

Bytes uuid_goal(const std::array<uint8_t, 16>& id, const Bytes& plan) {
    Cdr c;
    for (auto v : id) c.put<uint8_t>(v);
    c.out.b.insert(c.out.b.end(), plan.b.begin() + 4, plan.b.end());  // nav_msgs/Path; 8-aligned either way
    c.str("");  // controller_id
    c.str("");  // goal_checker_id
    c.str("");  // progress_checker_id (Jazzy)
    return c.out;
}


int drive(Peer& p, int domain, double secs) {
    World world(p, false);
    Bytes plan = straight_plan(0.0, 2.0);
    // the plan once a second: `plan` is volatile, a node that matches late still gets one
    world.run(secs, [] { return false; }, [&](int k) {
        if (k % 10 == 0) world.plan_w->write(&plan);
    });
    std::vector<World::Cmd> driving;
    for (auto& c : world.cmds)
        if (std::fabs(c.vx) + std::fabs(c.vy) > 1e-6) driving.push_back(c);
    if (driving.size() < 10) {
        std::printf("FAIL: %zu cmd_vel received, %zu non-zero; is the node on domain %d?\n", world.cmds.size(),
                    driving.size(), domain);
        return 1;
    }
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
    return ok ? 0 : 1;
}

// What Nav2's bt_navigator and `ros2 param` do over Fast DDS: read a parameter, send a follow_path goal and
// drive the simulated robot by the commands until it SUCCEEDS, then send a second goal and cancel it.
int follow_path(Peer& p, const std::string& node) {
    World world(p, true);
    const std::string act = "follow_path/_action/";
    ServiceClient send_goal(p, act + "send_goal", ros_if("nav2_msgs", "action", "FollowPath_SendGoal_Request"),
                            ros_if("nav2_msgs", "action", "FollowPath_SendGoal_Response"));
    ServiceClient get_result(p, act + "get_result", ros_if("nav2_msgs", "action", "FollowPath_GetResult_Request"),
                             ros_if("nav2_msgs", "action", "FollowPath_GetResult_Response"));
    ServiceClient cancel(p, act + "cancel_goal", ros_if("action_msgs", "srv", "CancelGoal_Request"),
                         ros_if("action_msgs", "srv", "CancelGoal_Response"));
    ServiceClient get_params(p, node + "/get_parameters", ros_if("rcl_interfaces", "srv", "GetParameters_Request"),
                             ros_if("rcl_interfaces", "srv", "GetParameters_Response"));
    DataReader* feedback = p.reader("rt/" + act + "feedback", ros_if("nav2_msgs", "action", "FollowPath_FeedbackMessage"), 500);
    // The status topic with rcl_action's QoS (reliable, transient local, keep last 1): rclcpp's action client
    // calls a server ready only when this topic's and the feedback topic's publishers have matched.
    DataReader* status_r = p.reader("rt/" + act + "status", ros("action_msgs", "GoalStatusArray"), 1, true);
    ServiceClient* clients[] = {&send_goal, &get_result, &cancel, &get_params};
    auto topic_matched = [](DataReader* r) {
        SubscriptionMatchedStatus sm;
        r->get_subscription_matched_status(sm);
        return sm.current_count > 0;
    };
    auto writer_matched = [](DataWriter* w) {
        PublicationMatchedStatus pm;
        w->get_publication_matched_status(pm);
        return pm.current_count > 0;
    };
    // Names of our endpoints that have not yet matched the node's (empty: all matched).
    auto unmatched = [&] {
        std::string missing;
        for (auto* c : clients)
            if (!c->matched()) missing += " " + c->name;
        if (!topic_matched(feedback)) missing += " feedback";
        if (!topic_matched(status_r)) missing += " status";
        if (!writer_matched(world.scan_w)) missing += " scan";
        if (!writer_matched(world.odom_w)) missing += " odom";
        if (!writer_matched(world.tf_w)) missing += " tf";
        return missing;
    };
    if (!world.run(20.0, [&] { return unmatched().empty(); }, [](int) {}))
        World::fail("not matched within 20 s:" + unmatched());
    // Matched here is not matched at the node: a reply its volatile writer sends before it has discovered
    // our reply reader is lost (ros2-client's servers do not wait for the client's reader, as rmw's do).
    world.run(1.0);
    // Wait until the status topic lists goal `id` with `want` (action_msgs/GoalStatus code).
    auto await_status = [&](const std::array<uint8_t, 16>& id, int8_t want, double timeout) {
        int8_t seen = -1;
        world.run(timeout, [&] {
            Bytes s;
            SampleInfo info;
            while (status_r->take_next_sample(&s, &info) == ReturnCode_t::RETCODE_OK) {
                if (!info.valid_data) continue;
                CdrIn in{s.b};  // action_msgs/GoalStatusArray: sequence<GoalStatus{GoalInfo{UUID, Time}, int8}>
                const auto n = in.get<uint32_t>();
                for (uint32_t i = 0; i < n && in.ok; ++i) {
                    std::array<uint8_t, 16> gid{};
                    for (auto& v : gid) v = in.get<uint8_t>();
                    in.get<int32_t>();
                    in.get<uint32_t>();
                    const auto st = in.get<int8_t>();
                    if (in.ok && gid == id) seen = st;
                }
            }
            return seen == want;
        }, [](int) {});
        if (seen != want)
            World::fail("the status topic shows goal status " + std::to_string(seen) + ", not " + std::to_string(want));
    };

    // ros2 param get max_speed xy_goal_tolerance
    double max_speed = 0, tol = 0;
    {
        Cdr c;
        c.put<uint32_t>(2);
        c.str("max_speed");
        c.str("xy_goal_tolerance");
        Bytes r = get_params.call(world, c.out);
        CdrIn in{r.b};
        const auto n = in.get<uint32_t>();
        double v[2] = {0, 0};
        uint8_t type[2] = {0, 0};
        for (uint32_t i = 0; i < n && i < 2 && in.ok; ++i) {  // rcl_interfaces/ParameterValue
            type[i] = in.get<uint8_t>();
            in.get<uint8_t>();  // bool_value
            in.get<int64_t>();
            v[i] = in.get<double>();
            in.str();
            for (int seq = 0; seq < 5; ++seq) {
                const auto len = in.get<uint32_t>();
                if (len != 0) World::fail("unexpected array value in get_parameters");
            }
        }
        if (!in.ok || n != 2 || type[0] != 3 || type[1] != 3) World::fail("get_parameters: malformed or non-double reply");
        max_speed = v[0];
        tol = v[1];
        if (max_speed != 0.5 || !(tol > 0 && tol < 1)) World::fail("get_parameters gave max_speed " + std::to_string(max_speed));
    }
    std::printf("fastdds peer: get_parameters max_speed=%.2f xy_goal_tolerance=%.2f\n", max_speed, tol);

    auto new_goal = [&](double x_end, std::array<uint8_t, 16>& id) {
        for (auto& v : id) v = static_cast<uint8_t>(std::rand());
        Bytes r = send_goal.call(world, uuid_goal(id, straight_plan(world.x, x_end)));
        CdrIn in{r.b};
        if (!in.get<uint8_t>() || !in.ok) World::fail("goal to x = " + std::to_string(x_end) + " rejected");
        Cdr c;
        for (auto v : id) c.put<uint8_t>(v);
        return get_result.send(c.out);
    };
    auto await_result = [&](const eprosima::fastrtps::rtps::SampleIdentity& id, double timeout, int8_t& status,
                            uint16_t& code) {
        Bytes r;
        if (!world.run(timeout, [&] { return get_result.reply(id, r); }, [](int) {})) return false;
        CdrIn in{r.b};
        status = in.get<int8_t>();
        in.get<uint8_t>();  // std_msgs/Empty
        code = in.get<uint16_t>();
        return in.ok;
    };

    // Goal 1: 1 m ahead, until the action succeeds.
    // Right after start-up RustDDS may still be discovering our /tf writer (Fast DDS's endpoints reach it
    // seconds after its reach us), and a goal it cannot locate the robot for ends ABORTED with TF_ERROR (102),
    // as Nav2's controller server ends it. Nav2's default behaviour tree then retries FollowPath; so do we,
    // for the first 15 s.
    std::array<uint8_t, 16> id1{};
    double t0 = now_s();
    const double t_first = t0;
    auto res1 = new_goal(1.0, id1);
    int8_t status = 0;
    uint16_t code = 0;
    int tf_retries = 0;
    for (;;) {
        if (!await_result(res1, 20.0, status, code)) World::fail("goal 1: no result within 20 s");
        if (!(status == 6 && code == 102 && now_s() - t_first < 15.0)) break;
        ++tf_retries;
        world.run(0.5);
        t0 = now_s();
        res1 = new_goal(1.0, id1);
    }
    if (tf_retries) std::printf("fastdds peer: goal 1 sent %d more time(s) after TF_ERROR at start-up\n", tf_retries);
    const double t_done = now_s();
    const double err = std::hypot(world.x - 1.0, world.y);
    if (status != 4 || code != 0) World::fail("goal 1 ended with status " + std::to_string(status) + ", error " + std::to_string(code));
    if (err > tol + 0.05) World::fail("goal 1 succeeded " + std::to_string(err) + " m from the goal");
    size_t fb = 0;
    float first = -1, last = -1;
    {
        Bytes s;
        SampleInfo info;
        while (feedback->take_next_sample(&s, &info) == ReturnCode_t::RETCODE_OK) {
            if (!info.valid_data || s.b.size() < 4 + 16 + 8 || std::memcmp(s.b.data() + 4, id1.data(), 16)) continue;
            float d;
            std::memcpy(&d, s.b.data() + 4 + 16, 4);
            if (first < 0) first = d;
            last = d;
            ++fb;
        }
    }
    if (fb < 5 || !(first > last)) World::fail("goal 1: " + std::to_string(fb) + " feedback messages");
    await_status(id1, 4, 2.0);  // SUCCEEDED
    world.run(1.0);
    for (auto& c : world.cmds)
        if (c.t > t_done + 0.3 && (c.vx != 0 || c.vy != 0)) World::fail("motion later than 0.3 s after success");
    std::printf("fastdds peer: goal 1 SUCCEEDED after %.1f s, %.3f m from the goal, %zu feedback messages (distance %.2f -> %.2f m); the status topic agrees\n",
                t_done - t0, err, fb, first, last);

    // Goal 2: 1.5 m further; cancel it while the robot drives.
    std::array<uint8_t, 16> id2{};
    const double t_goal = now_s();
    auto res2 = new_goal(world.x + 1.5, id2);
    world.run(1.5);
    size_t moving = 0;
    for (auto& c : world.cmds) moving += c.t > t_goal && c.vx > 0.05;
    if (moving < 5) World::fail("goal 2: only " + std::to_string(moving) + " driving commands in 1.5 s");
    const double t_cancel = now_s();
    {
        Cdr c;  // action_msgs/GoalInfo: the goal id and a zero stamp
        for (auto v : id2) c.put<uint8_t>(v);
        c.put<int32_t>(0);
        c.put<uint32_t>(0);
        Bytes r = cancel.call(world, c.out);
        CdrIn in{r.b};
        const auto rc = in.get<int8_t>();
        const auto n = in.get<uint32_t>();
        if (!in.ok || rc != 0 || n != 1 || in.pos + 16 > r.b.size() || std::memcmp(r.b.data() + in.pos, id2.data(), 16))
            World::fail("cancel answered return_code " + std::to_string(rc) + " for " + std::to_string(n) + " goals");
    }
    if (!await_result(res2, 5.0, status, code)) World::fail("goal 2: no result within 5 s of the cancel");
    if (status != 5) World::fail("goal 2 ended with status " + std::to_string(status) + ", not CANCELED");
    await_status(id2, 5, 2.0);  // CANCELED
    world.run(1.0);
    double first_zero = -1;
    for (auto& c : world.cmds) {
        if (c.t <= t_cancel) continue;
        const bool zero = c.vx == 0 && c.vy == 0;
        if (zero && first_zero < 0) first_zero = c.t - t_cancel;
        if (!zero && c.t > t_cancel + 0.3) World::fail("motion later than 0.3 s after the cancel");
    }
    if (first_zero < 0 || first_zero > 0.3) World::fail("no zero cmd_vel within 0.3 s of the cancel");
    std::printf("fastdds peer: goal 2 CANCELED after %.1f s of driving; zero cmd_vel %.2f s after the cancel request; the status topic agrees\n",
                t_cancel - t_goal, first_zero);
    std::printf("PASS\n");
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    const char* dom = std::getenv("ROS_DOMAIN_ID");
    const int domain = dom ? std::atoi(dom) : 0;
    const std::string scenario = argc > 1 ? argv[1] : "drive";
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
        std::printf("FAIL: cannot create a Fast DDS participant on domain %d\n", domain);
        return 1;
    }
    p.pub = p.dp->create_publisher(PUBLISHER_QOS_DEFAULT);
    p.sub = p.dp->create_subscriber(SUBSCRIBER_QOS_DEFAULT);
    int rc = 2;
    if (scenario == "drive") {
        rc = drive(p, domain, argc > 2 ? std::atof(argv[2]) : 8.0);
    } else if (scenario == "follow_path") {
        const char* node = std::getenv("FASTDDS_PEER_NODE");
        rc = follow_path(p, node ? node : "dfps_nav_local_planner");
    } else {
        std::fprintf(stderr, "fastdds_peer: unknown scenario %s (drive or follow_path)\n", scenario.c_str());
    }
    p.dp->delete_contained_entities();
    DomainParticipantFactory::get_instance()->delete_participant(p.dp);
    return rc;
}
