// wifi_latency: per-packet uplink delay of a robot's control frames in an 802.11ax BSS (ns-3 3.37).
//
// One AP, nSta stations within a few metres (no frame errors), HE-MCS7, 20 MHz, 0.8 us GI,
// one access category (BE). Station 0 is the robot: a 200-byte UDP payload every 100 ms to
// the AP. The other stations carry background traffic: an offered load [Mb/s] per station
// uplink (to the AP) and downlink (from the AP), Poisson, CBR or saturated, with its own
// UDP payload size. Without OFDMA: A-MPDU and BlockAck off, every frame an HE SU PPDU with
// a normal ACK (the latency model's assumption). With --ofdma: RrMultiUserScheduler with
// DL OFDMA and UL OFDMA (Basic Trigger frames); BlockAck agreements on (the scheduler serves
// only stations with one), A-MPDU of one MPDU.
//
// Delay of a robot packet = its reception at the AP's MAC (end of the data PPDU, before the
// ACK) minus its hand-over to the robot station's MAC (MacTx). Output: one line per robot
// packet "seq enqueue_s delay_s" (delay "nan" if never received), plus "#" comment lines
// with the configuration, the measured PPDU duration of the robot's first data frame and
// the data frames per second the AP received. PHY: ns-3's spectrum PHY (it receives HE MU
// and TB PPDUs), or with --yans the cheaper YANS PHY (SU only, the same timing here).
//
// Build: g++ -O2 -std=c++17 wifi_latency.cc $(pkg-config --cflags --libs ns3-wifi
// ns3-applications ns3-internet ns3-mobility) (the Makefile's validate-ns3 target).

#include "ns3/applications-module.h"
#include "ns3/core-module.h"
#include "ns3/internet-module.h"
#include "ns3/mobility-module.h"
#include "ns3/network-module.h"
#include "ns3/spectrum-module.h"
#include "ns3/wifi-module.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

using namespace ns3;

namespace
{

// UDP sender with Poisson, CBR or saturated (a CBR far above capacity) packet times.
class LoadSender : public Application
{
  public:
    // mbps: offered load [Mb/s]; saturated: 4x the channel's capacity (~27 Mb/s of
    // 1000-byte frames) shared by ``senders`` stations, so the MAC queues stay full
    // without the simulator spending its time dropping packets
    void Configure(Address peer, uint32_t bytes, double mbps, std::string kind, uint32_t senders)
    {
        m_peer = peer;
        m_bytes = bytes;
        m_kind = kind;
        double rate = mbps * 1e6 / (8.0 * bytes); // packets/s
        if (kind == "saturated")
        {
            rate = 108e6 / (8.0 * bytes) / std::max(1U, senders);
        }
        m_mean = rate > 0 ? 1.0 / rate : 0.0;
    }

  private:
    void StartApplication() override
    {
        if (m_mean <= 0)
        {
            return;
        }
        m_socket = Socket::CreateSocket(GetNode(), UdpSocketFactory::GetTypeId());
        m_socket->Connect(m_peer);
        m_exp = CreateObject<ExponentialRandomVariable>();
        m_exp->SetAttribute("Mean", DoubleValue(m_mean));
        m_uni = CreateObject<UniformRandomVariable>();
        m_event = Simulator::Schedule(Seconds(m_uni->GetValue(0.0, m_mean)),
                                      &LoadSender::Send,
                                      this);
    }

    void StopApplication() override
    {
        Simulator::Cancel(m_event);
        if (m_socket)
        {
            m_socket->Close();
        }
    }

    void Send()
    {
        m_socket->Send(Create<Packet>(m_bytes));
        double gap = m_kind == "poisson" ? m_exp->GetValue() : m_mean;
        m_event = Simulator::Schedule(Seconds(gap), &LoadSender::Send, this);
    }

    Address m_peer;
    uint32_t m_bytes{0};
    std::string m_kind;
    double m_mean{0};
    Ptr<Socket> m_socket;
    Ptr<ExponentialRandomVariable> m_exp;
    Ptr<UniformRandomVariable> m_uni;
    EventId m_event;
};

std::map<uint64_t, double> g_enqueue; // robot packet uid -> MacTx time [s]
std::map<uint64_t, double> g_rx;      // robot packet uid -> MacRx time at the AP [s]
std::vector<uint64_t> g_order;
double g_ppdu = -1.0;
double g_measureFrom = 0.0;
uint32_t g_robotBytes = 200;

void
RobotMacTx(Ptr<const Packet> packet)
{
    if (Simulator::Now().GetSeconds() < g_measureFrom || packet->GetSize() < g_robotBytes)
    {
        return;
    }
    g_enqueue[packet->GetUid()] = Simulator::Now().GetSeconds();
    g_order.push_back(packet->GetUid());
}

uint64_t g_apRx = 0; // every data frame the AP's MAC received in the measurement

void
ApMacRx(Ptr<const Packet> packet)
{
    if (Simulator::Now().GetSeconds() >= g_measureFrom)
    {
        ++g_apRx;
    }
    auto it = g_enqueue.find(packet->GetUid());
    if (it != g_enqueue.end() && g_rx.find(packet->GetUid()) == g_rx.end())
    {
        g_rx[packet->GetUid()] = Simulator::Now().GetSeconds();
    }
}

void
RobotPsduTx(WifiConstPsduMap psdus, WifiTxVector txVector, double)
{
    if (g_ppdu >= 0 || Simulator::Now().GetSeconds() < g_measureFrom)
    {
        return;
    }
    for (const auto& [staId, psdu] : psdus)
    {
        if (psdu->GetHeader(0).IsQosData() && psdu->GetSize() > g_robotBytes)
        {
            g_ppdu = WifiPhy::CalculateTxDuration(psdus, txVector, WIFI_PHY_BAND_5GHZ).GetSeconds();
            std::printf("# robot PSDU %u bytes, PPDU %.3f us, format %d\n",
                        psdu->GetSize(),
                        g_ppdu * 1e6,
                        static_cast<int>(txVector.GetPreambleType()));
        }
    }
}

// --airtime: PPDUs of every device by preamble type (an HE TB PPDU of several stations
// counted once) and the robot's PHY state durations, within the measurement
std::map<int, std::pair<uint64_t, double>> g_formats;
std::map<int, uint64_t> g_robotFormats;
std::map<int, double> g_robotStates;
double g_lastTb = -1.0;

void
AnyPsduTx(WifiConstPsduMap psdus, WifiTxVector txVector, double)
{
    double now = Simulator::Now().GetSeconds();
    if (now < g_measureFrom)
    {
        return;
    }
    int preamble = static_cast<int>(txVector.GetPreambleType());
    if (txVector.GetPreambleType() == WIFI_PREAMBLE_HE_TB)
    {
        if (now == g_lastTb)
        {
            return;
        }
        g_lastTb = now;
    }
    auto& entry = g_formats[preamble];
    entry.first += 1;
    entry.second += WifiPhy::CalculateTxDuration(psdus, txVector, WIFI_PHY_BAND_5GHZ).GetSeconds();
}

void
RobotFormat(WifiConstPsduMap psdus, WifiTxVector txVector, double)
{
    if (Simulator::Now().GetSeconds() < g_measureFrom)
    {
        return;
    }
    for (const auto& [staId, psdu] : psdus)
    {
        if (psdu->GetSize() > g_robotBytes)
        {
            g_robotFormats[static_cast<int>(txVector.GetPreambleType())] += 1;
        }
    }
}

void
RobotState(Time start, Time duration, WifiPhyState state)
{
    if (start.GetSeconds() >= g_measureFrom)
    {
        g_robotStates[static_cast<int>(state)] += duration.GetSeconds();
    }
}

// --serviceOut: every station's data-frame attempts (PPDU start), acknowledged and dropped
// MPDUs, one line "time_s station event" (T attempt, A acked, D dropped), within the
// measurement; the per-frame service times and attempt counts of every station
FILE* g_service = nullptr;

void
StaPsduTx(uint32_t sta, WifiConstPsduMap psdus, WifiTxVector, double)
{
    double now = Simulator::Now().GetSeconds();
    if (g_service == nullptr || now < g_measureFrom)
    {
        return;
    }
    for (const auto& [staId, psdu] : psdus)
    {
        if (psdu->GetHeader(0).IsQosData())
        {
            std::fprintf(g_service, "%.9f %u T\n", now, sta);
            return;
        }
    }
}

void
StaAcked(uint32_t sta, Ptr<const WifiMpdu> mpdu)
{
    double now = Simulator::Now().GetSeconds();
    if (g_service != nullptr && now >= g_measureFrom && mpdu->GetHeader().IsQosData())
    {
        std::fprintf(g_service, "%.9f %u A\n", now, sta);
    }
}

void
StaDropped(uint32_t sta, WifiMacDropReason, Ptr<const WifiMpdu> mpdu)
{
    double now = Simulator::Now().GetSeconds();
    if (g_service != nullptr && now >= g_measureFrom && mpdu->GetHeader().IsQosData())
    {
        std::fprintf(g_service, "%.9f %u D\n", now, sta);
    }
}

} // namespace

int
main(int argc, char* argv[])
{
    uint32_t nSta = 8;
    double bgUlMbps = 0.0;
    double bgDlMbps = 0.0;
    uint32_t bgBytes = 1000;
    std::string bgKind = "poisson";
    bool ofdma = false;
    double simTime = 30.0;
    uint32_t seed = 1;
    uint32_t robotBytes = 200;
    double robotPeriod = 0.1;
    std::string out = "";
    std::string serviceOut = "";
    double accessReqMs = 0.0;
    bool yans = false;
    bool airtimeStats = false;
    double macLifetimeMs = 500.0;

    CommandLine cmd(__FILE__);
    cmd.AddValue("nSta", "stations incl. the robot", nSta);
    cmd.AddValue("bgUlMbps", "uplink load per background station [Mb/s]", bgUlMbps);
    cmd.AddValue("bgDlMbps", "downlink load per background station [Mb/s]", bgDlMbps);
    cmd.AddValue("bgBytes", "UDP payload of background packets [bytes]", bgBytes);
    cmd.AddValue("bgKind", "poisson, cbr or saturated", bgKind);
    cmd.AddValue("ofdma", "DL+UL OFDMA (RrMultiUserScheduler)", ofdma);
    cmd.AddValue("simTime", "simulated time [s]", simTime);
    cmd.AddValue("seed", "run number", seed);
    cmd.AddValue("robotBytes", "UDP payload of the robot's packets [bytes]", robotBytes);
    cmd.AddValue("robotPeriod", "robot send period [s]", robotPeriod);
    cmd.AddValue("accessReqMs", "OFDMA: AP's channel-access request interval [ms] (0: off)", accessReqMs);
    cmd.AddValue("yans", "YANS PHY instead of the spectrum PHY (SU only; faster)", yans);
    cmd.AddValue("macLifetimeMs",
                 "WifiMacQueue MaxDelay, the MSDU lifetime [ms] (ns-3's default 500)",
                 macLifetimeMs);
    cmd.AddValue("airtime", "print PPDU counts/airtime by format and the robot's PHY states",
                 airtimeStats);
    cmd.AddValue("out", "per-packet output file (default stdout)", out);
    cmd.AddValue("serviceOut",
                 "every station's data attempts / acked / dropped MPDUs (file; default none)",
                 serviceOut);
    cmd.Parse(argc, argv);
    g_robotBytes = robotBytes;

    // the MSDU lifetime of every MAC queue (ns-3's 500 ms default, the standard's
    // dot11EDCATableMSDULifetime of 500 TU): a frame older than this is discarded
    Config::SetDefault("ns3::WifiMacQueue::MaxDelay", TimeValue(MilliSeconds(macLifetimeMs)));
    RngSeedManager::SetSeed(7);
    RngSeedManager::SetRun(seed);

    NodeContainer apNode;
    apNode.Create(1);
    NodeContainer staNodes;
    staNodes.Create(nSta);

    // the spectrum PHY (ns-3 receives HE MU and TB PPDUs on it), log-distance loss;
    // --yans: the cheaper YANS PHY (SU only; same timing without frame errors)
    SpectrumWifiPhyHelper spectrumPhy;
    YansWifiPhyHelper yansPhy;
    WifiPhyHelper* phyHelper = &spectrumPhy;
    if (yans && !ofdma)
    {
        YansWifiChannelHelper yansChannel = YansWifiChannelHelper::Default();
        yansPhy.SetChannel(yansChannel.Create());
        phyHelper = &yansPhy;
    }
    else
    {
        Ptr<MultiModelSpectrumChannel> spectrum = CreateObject<MultiModelSpectrumChannel>();
        spectrum->AddPropagationLossModel(CreateObject<LogDistancePropagationLossModel>());
        spectrum->SetPropagationDelayModel(CreateObject<ConstantSpeedPropagationDelayModel>());
        spectrumPhy.SetChannel(spectrum);
    }
    WifiPhyHelper& phy = *phyHelper;
    phy.Set("ChannelSettings", StringValue("{36, 20, BAND_5GHZ, 0}"));

    WifiHelper wifi;
    wifi.SetStandard(WIFI_STANDARD_80211ax);
    wifi.SetRemoteStationManager("ns3::ConstantRateWifiManager",
                                 "DataMode",
                                 StringValue("HeMcs7"),
                                 "ControlMode",
                                 StringValue("OfdmRate24Mbps"));
    wifi.ConfigHeOptions("GuardInterval", TimeValue(NanoSeconds(800)));

    Ssid ssid("robot-bss");
    WifiMacHelper mac;
    mac.SetType("ns3::StaWifiMac", "Ssid", SsidValue(ssid), "ActiveProbing", BooleanValue(false));
    NetDeviceContainer staDevs = wifi.Install(phy, mac, staNodes);
    mac.SetType("ns3::ApWifiMac", "Ssid", SsidValue(ssid), "EnableBeaconJitter", BooleanValue(false));
    if (ofdma)
    {
        Config::SetDefault("ns3::WifiDefaultAckManager::DlMuAckSequenceType",
                           EnumValue(WifiAcknowledgment::DL_MU_AGGREGATE_TF));
        mac.SetMultiUserScheduler("ns3::RrMultiUserScheduler",
                                  "EnableUlOfdma",
                                  BooleanValue(true),
                                  "EnableBsrp",
                                  BooleanValue(false),
                                  "NStations",
                                  UintegerValue(std::min<uint32_t>(nSta, 9)),
                                  "AccessReqInterval",
                                  TimeValue(MilliSeconds(accessReqMs)));
    }
    NetDeviceContainer apDev = wifi.Install(phy, mac, apNode);

    // one MPDU per PPDU; normal ACK without OFDMA, BlockAck with it
    NetDeviceContainer all(apDev, staDevs);
    for (uint32_t i = 0; i < all.GetN(); ++i)
    {
        Ptr<WifiMac> wmac = DynamicCast<WifiNetDevice>(all.Get(i))->GetMac();
        for (std::string ac : {"BE", "BK", "VI", "VO"})
        {
            if (ofdma)
            {
                break; // ns-3 defaults: A-MPDU and BlockAck agreements (MU needs them)
            }
            wmac->SetAttribute(ac + "_MaxAmpduSize", UintegerValue(ofdma ? 65535 : 0));
            wmac->SetAttribute(ac + "_MaxAmsduSize", UintegerValue(0));
            wmac->SetAttribute(ac + "_BlockAckThreshold", UintegerValue(ofdma ? 1 : 0));
        }
    }

    MobilityHelper mobility;
    Ptr<ListPositionAllocator> positions = CreateObject<ListPositionAllocator>();
    positions->Add(Vector(0.0, 0.0, 0.0));
    for (uint32_t i = 0; i < nSta; ++i)
    {
        double angle = 2.0 * M_PI * i / nSta;
        positions->Add(Vector(3.0 * std::cos(angle), 3.0 * std::sin(angle), 0.0));
    }
    mobility.SetPositionAllocator(positions);
    mobility.SetMobilityModel("ns3::ConstantPositionMobilityModel");
    mobility.Install(apNode);
    mobility.Install(staNodes);

    InternetStackHelper stack;
    stack.Install(apNode);
    stack.Install(staNodes);
    Ipv4AddressHelper address;
    address.SetBase("10.1.0.0", "255.255.0.0");
    Ipv4InterfaceContainer apIf = address.Assign(apDev);
    Ipv4InterfaceContainer staIf = address.Assign(staDevs);
    // static ARP: no ARP exchange inside the measurement
    Ipv4StaticRoutingHelper routing;
    (void)routing;
    Config::SetDefault("ns3::ArpCache::AliveTimeout", TimeValue(Seconds(3600)));

    uint16_t port = 9;
    PacketSinkHelper sink("ns3::UdpSocketFactory", InetSocketAddress(Ipv4Address::GetAny(), port));
    sink.Install(apNode).Start(Seconds(0.0));
    sink.Install(staNodes).Start(Seconds(0.0));

    double start = 1.0;
    g_measureFrom = start + 1.0;
    // the robot: station 0, a packet every robotPeriod
    UdpClientHelper robot(apIf.GetAddress(0), port);
    robot.SetAttribute("MaxPackets", UintegerValue(4294967295U));
    robot.SetAttribute("Interval", TimeValue(Seconds(robotPeriod)));
    robot.SetAttribute("PacketSize", UintegerValue(robotBytes));
    ApplicationContainer robotApp = robot.Install(staNodes.Get(0));
    robotApp.Start(Seconds(start + 0.0123));
    robotApp.Stop(Seconds(simTime));

    for (uint32_t i = 1; i < nSta; ++i)
    {
        if (bgUlMbps > 0 || bgKind == "saturated")
        {
            Ptr<LoadSender> ul = CreateObject<LoadSender>();
            ul->Configure(InetSocketAddress(apIf.GetAddress(0), port),
                          bgBytes,
                          bgUlMbps,
                          bgKind,
                          nSta - 1);
            staNodes.Get(i)->AddApplication(ul);
            ul->SetStartTime(Seconds(start));
            ul->SetStopTime(Seconds(simTime + 1.0));
        }
        if (bgDlMbps > 0)
        {
            Ptr<LoadSender> dl = CreateObject<LoadSender>();
            std::string kind = bgKind == "saturated" ? "cbr" : bgKind;
            dl->Configure(InetSocketAddress(staIf.GetAddress(i), port),
                          bgBytes,
                          bgDlMbps,
                          kind,
                          nSta - 1);
            apNode.Get(0)->AddApplication(dl);
            dl->SetStartTime(Seconds(start));
            dl->SetStopTime(Seconds(simTime + 1.0));
        }
    }

    Ptr<WifiNetDevice> robotDev = DynamicCast<WifiNetDevice>(staDevs.Get(0));
    robotDev->GetMac()->TraceConnectWithoutContext("MacTx", MakeCallback(&RobotMacTx));
    robotDev->GetPhy()->TraceConnectWithoutContext("PhyTxPsduBegin", MakeCallback(&RobotPsduTx));
    Ptr<WifiNetDevice> apWifi = DynamicCast<WifiNetDevice>(apDev.Get(0));
    apWifi->GetMac()->TraceConnectWithoutContext("MacRx", MakeCallback(&ApMacRx));

    if (airtimeStats)
    {
        for (uint32_t i = 0; i < all.GetN(); ++i)
        {
            DynamicCast<WifiNetDevice>(all.Get(i))
                ->GetPhy()
                ->TraceConnectWithoutContext("PhyTxPsduBegin", MakeCallback(&AnyPsduTx));
        }
        robotDev->GetPhy()->TraceConnectWithoutContext("PhyTxPsduBegin",
                                                       MakeCallback(&RobotFormat));
        robotDev->GetPhy()->GetState()->TraceConnectWithoutContext("State",
                                                                   MakeCallback(&RobotState));
    }
    if (!serviceOut.empty())
    {
        g_service = std::fopen(serviceOut.c_str(), "w");
        for (uint32_t i = 0; i < nSta; ++i)
        {
            Ptr<WifiNetDevice> dev = DynamicCast<WifiNetDevice>(staDevs.Get(i));
            dev->GetPhy()->TraceConnectWithoutContext("PhyTxPsduBegin",
                                                      MakeBoundCallback(&StaPsduTx, i));
            dev->GetMac()->TraceConnectWithoutContext("AckedMpdu",
                                                      MakeBoundCallback(&StaAcked, i));
            dev->GetMac()->TraceConnectWithoutContext("DroppedMpdu",
                                                      MakeBoundCallback(&StaDropped, i));
        }
    }
    Simulator::Stop(Seconds(simTime + 1.0));
    Simulator::Run();
    if (g_service != nullptr)
    {
        std::fclose(g_service);
    }

    FILE* file = out.empty() ? stdout : std::fopen(out.c_str(), "w");
    std::fprintf(file,
                 "# nSta %u bgUlMbps %g bgDlMbps %g bgBytes %u bgKind %s ofdma %d simTime %g seed %u "
                 "macLifetimeMs %g\n",
                 nSta,
                 bgUlMbps,
                 bgDlMbps,
                 bgBytes,
                 bgKind.c_str(),
                 ofdma ? 1 : 0,
                 simTime,
                 seed,
                 macLifetimeMs);
    std::fprintf(file, "# robot_ppdu_us %.3f\n", g_ppdu * 1e6);
    std::fprintf(file,
                 "# ap_rx_frames_per_s %.1f\n",
                 g_apRx / std::max(1e-9, simTime + 1.0 - g_measureFrom));
    for (const auto& [preamble, entry] : g_formats)
    {
        std::fprintf(file,
                     "# airtime preamble %d ppdus %lu seconds %.6f\n",
                     preamble,
                     static_cast<unsigned long>(entry.first),
                     entry.second);
    }
    for (const auto& [preamble, count] : g_robotFormats)
    {
        std::fprintf(file,
                     "# robot_ppdus preamble %d count %lu\n",
                     preamble,
                     static_cast<unsigned long>(count));
    }
    for (const auto& [state, seconds] : g_robotStates)
    {
        std::fprintf(file, "# robot_phy_state %d seconds %.6f\n", state, seconds);
    }
    uint32_t seq = 0;
    for (uint64_t uid : g_order)
    {
        double t0 = g_enqueue[uid];
        if (t0 > simTime - 0.5)
        {
            continue; // too late to be delivered before the end
        }
        auto rx = g_rx.find(uid);
        if (rx == g_rx.end())
        {
            std::fprintf(file, "%u %.9f nan\n", seq++, t0);
        }
        else
        {
            std::fprintf(file, "%u %.9f %.9f\n", seq++, t0, rx->second - t0);
        }
    }
    if (file != stdout)
    {
        std::fclose(file);
    }
    Simulator::Destroy();
    return 0;
}
