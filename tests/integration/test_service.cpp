// End-to-end tests of varimeshd through the varimesh CLI and raw HTTP.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>

#include <atomic>
#include <chrono>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "daemon.h"
#include "fixtures/shapes.h"
#include "mesh/io.h"
#include "mesh/validate.h"
#include "mesh/vector_math.h"

namespace varimesh::testing {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

std::string sphere_off(int resolution = 16) {
  Geometry g;
  g.surface = fixtures::uv_sphere(resolution, 2 * resolution);
  return write_geometry(g, Format::Off);
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string upload(client::HttpClient& c, const std::string& bytes) {
  auto r = c.request("POST", "/v1/inputs", bytes, "application/octet-stream");
  EXPECT_EQ(r.status, 201) << r.body;
  return json::parse(r.body).value("id", "");
}

// The 48 x 24 torus fixture as an OFF input.
std::string upload_torus(client::HttpClient& c) {
  Geometry torus;
  torus.surface = fixtures::torus(48, 24);
  return upload(c, write_geometry(torus, Format::Off));
}

client::HttpResponse submit(client::HttpClient& c, const std::string& kind, const std::string& input,
                            const json& params = json::object()) {
  return c.request("POST", "/v1/jobs", json{{"kind", kind}, {"input", input}, {"params", params}}.dump(),
                   "application/json");
}

std::string submit_ok(client::HttpClient& c, const std::string& kind, const std::string& input,
                      const json& params = json::object()) {
  auto r = submit(c, kind, input, params);
  EXPECT_EQ(r.status, 202) << r.body;
  EXPECT_FALSE(r.header("location").empty());
  return json::parse(r.body).value("id", "");
}

json status(client::HttpClient& c, const std::string& id) {
  auto r = c.request("GET", "/v1/jobs/" + id);
  EXPECT_EQ(r.status, 200) << r.body;
  return json::parse(r.body);
}

// Polls until the job is in one of `states` or `seconds` pass.
json wait_state(client::HttpClient& c, const std::string& id, const std::set<std::string>& states, double seconds = 60) {
  auto until = Clock::now() + std::chrono::milliseconds(int(seconds * 1000));
  json job;
  while (Clock::now() < until) {
    job = status(c, id);
    if (states.count(job.value("state", ""))) return job;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return job;
}

json problem_of(const client::HttpResponse& r) {
  EXPECT_EQ(r.header("content-type"), "application/problem+json") << r.body;
  json p = json::parse(r.body, nullptr, false);
  EXPECT_TRUE(p.is_object()) << r.body;
  EXPECT_EQ(p.value("status", 0), r.status);
  return p;
}

// Sends raw bytes on a fresh connection and returns what comes back before the
// server closes it or `seconds` pass (plain sockets: the test controls every byte).
std::string raw_exchange(std::uint16_t port, const std::string& bytes, double seconds = 5) {
  int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(port);
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
    ::close(fd);
    return "";
  }
  timeval timeout{long(seconds), long((seconds - std::floor(seconds)) * 1e6)};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
  std::string out;
  char buffer[4096];
  for (ssize_t n; (n = ::recv(fd, buffer, sizeof buffer, 0)) > 0;) out.append(buffer, std::size_t(n));
  ::close(fd);
  return out;
}

class Service : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = make_temp_dir(::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  void TearDown() override {
    daemon.reset();
    fs::remove_all(dir);
  }
  Daemon& start(std::vector<std::string> args = {"--workers", "2", "--test-kinds"}) {
    daemon = std::make_unique<Daemon>(dir, args);
    EXPECT_TRUE(daemon->start()) << daemon->log();
    return *daemon;
  }
  std::vector<std::string> cli(std::vector<std::string> args) const {
    args.insert(args.begin(), {"--server", daemon->url()});
    return args;
  }
  fs::path dir;
  std::unique_ptr<Daemon> daemon;
};

TEST_F(Service, InspectThroughTheCliFromSubmitToResult) {
  start();
  fs::path input = dir / "sphere.off", output = dir / "out.obj";
  std::string off = sphere_off();
  write_text(input, off);
  auto r = run_cli(cli({"submit", "inspect", input.string(), "--wait", "-o", output.string()}));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  json statistics = json::parse(r.out);
  EXPECT_EQ(statistics["surface"]["closed"], true);
  EXPECT_EQ(statistics["surface"]["genus"], 0);
  EXPECT_EQ(statistics["surface"]["self_intersections"], 0);
  EXPECT_NE(r.err.find("succeeded"), std::string::npos) << r.err;  // the progress lines

  std::ifstream in(output);
  std::string obj((std::istreambuf_iterator<char>(in)), {});
  Geometry written = read_geometry(obj), original = read_geometry(off);
  ASSERT_EQ(written.surface.vertex_count(), original.surface.vertex_count());
  ASSERT_EQ(written.surface.face_count(), original.surface.face_count());
}

TEST_F(Service, DracoResultDecodesToTheInput) {
  start();
  auto c = daemon->client();
  std::string off = sphere_off(24);
  std::string job = submit_ok(c, "inspect", upload(c, off));
  ASSERT_EQ(wait_state(c, job, {"succeeded", "failed"})["state"], "succeeded");
  auto r = c.request("GET", "/v1/jobs/" + job + "/result");
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(r.header("transfer-encoding"), "chunked");
  Geometry decoded = read_geometry(r.body), original = read_geometry(off);
  EXPECT_EQ(decoded.source_format, Format::Draco);
  ASSERT_EQ(decoded.surface.vertex_count(), original.surface.vertex_count());
  ASSERT_EQ(decoded.surface.face_count(), original.surface.face_count());
  // Default quantization is 14 bits over the bounding box (extent 2): every
  // decoded vertex lies within a quantization step of an input vertex.
  double worst = 0;
  for (const auto& p : decoded.surface.positions) {
    double nearest = 1e300;
    for (const auto& q : original.surface.positions)
      nearest = std::min(nearest, std::max({std::abs(p[0] - q[0]), std::abs(p[1] - q[1]), std::abs(p[2] - q[2])}));
    worst = std::max(worst, nearest);
  }
  EXPECT_LT(worst, 2.0 / (1 << 13));

  for (const char* format : {"obj", "ply", "off", "stl"}) {
    auto converted = c.request("GET", "/v1/jobs/" + job + "/result?format=" + format);
    ASSERT_EQ(converted.status, 200) << format;
    EXPECT_EQ(read_geometry(converted.body).surface.face_count(), original.surface.face_count()) << format;
  }
  auto bad = c.request("GET", "/v1/jobs/" + job + "/result?format=vtu");
  EXPECT_EQ(bad.status, 422);
  EXPECT_EQ(problem_of(bad)["field"], "format");
  // A misspelt parameter is named, not ignored, wherever parameters are taken.
  auto misspelt = c.request("GET", "/v1/jobs/" + job + "/result?position_quantization=0");
  EXPECT_EQ(misspelt.status, 400);
  EXPECT_EQ(problem_of(misspelt)["field"], "position_quantization") << misspelt.body;
  auto misspelt_list = c.request("GET", "/v1/jobs?limt=5");
  EXPECT_EQ(misspelt_list.status, 400);
  EXPECT_EQ(problem_of(misspelt_list)["field"], "limt") << misspelt_list.body;
  auto misspelt_upload = c.request("POST", "/v1/inputs?fromat=off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
                                   "application/octet-stream");
  EXPECT_EQ(misspelt_upload.status, 400);
  EXPECT_EQ(problem_of(misspelt_upload)["field"], "fromat") << misspelt_upload.body;
  // A NUL in an echoed value no longer cuts the detail short.
  auto nul = c.request("GET", "/v1/jobs/" + job + "/result?format=o%00bj");
  EXPECT_EQ(nul.status, 422);
  EXPECT_NE(problem_of(nul)["detail"].get<std::string>().find("bj'"), std::string::npos) << nul.body;
}

TEST_F(Service, ReconstructJobGivesAClosedSurfaceAndOrientedPoints) {
  start();
  auto c = daemon->client();
  // Unoriented points spread evenly on the unit sphere (Fibonacci), written as XYZ.
  std::ostringstream xyz;
  xyz.precision(17);
  const int count = 2000;
  for (int i = 0; i < count; ++i) {
    double z = 1 - 2 * (i + 0.5) / count, r = std::sqrt(1 - z * z), phi = 2.399963229728653 * i;
    xyz << r * std::cos(phi) << " " << r * std::sin(phi) << " " << z << "\n";
  }
  std::string input = upload(c, xyz.str());
  std::string job = submit_ok(c, "reconstruct", input);
  json done = wait_state(c, job, {"succeeded", "failed"});
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  const json& s = done["statistics"];
  EXPECT_TRUE(s["output"]["closed"].get<bool>());
  EXPECT_TRUE(s["output"]["manifold"].get<bool>());
  EXPECT_EQ(s["output"]["genus"], 0);
  EXPECT_LT(s["distance"]["mean"].get<double>(), 0.01);
  EXPECT_LT(s["eigen_residual"].get<double>(), 1e-6);
  EXPECT_GT(s["steiner_points"].get<double>(), 0);
  EXPECT_EQ(s["contouring"], "surface_mesher");
  EXPECT_FALSE(s["denoised"].get<bool>());  // clean points: no denoising
  EXPECT_GE(s["noise_level"].get<double>(), 0.0);

  auto mesh = c.request("GET", "/v1/jobs/" + job + "/result");
  ASSERT_EQ(mesh.status, 200);
  Geometry decoded = read_geometry(mesh.body);
  EXPECT_EQ(decoded.surface.face_count(), s["output"]["faces"].get<std::size_t>());
  auto points = c.request("GET", "/v1/jobs/" + job + "/result?artifact=points&format=ply");
  ASSERT_EQ(points.status, 200);
  Geometry oriented = read_geometry(points.body);
  ASSERT_EQ(oriented.surface.vertex_normals.size(), oriented.surface.positions.size());
  for (std::size_t i = 0; i < oriented.surface.positions.size(); ++i) {
    const auto &p = oriented.surface.positions[i], &n = oriented.surface.vertex_normals[i];
    EXPECT_GT(p[0] * n[0] + p[1] * n[1] + p[2] * n[2], 0) << "point " << i;
  }

  // Points on a plane bound no volume: refused at submission.
  std::ostringstream flat;
  for (int i = 0; i < 100; ++i) flat << i % 10 << " " << i / 10 << " 0\n";
  auto refused = submit(c, "reconstruct", upload(c, flat.str()));
  EXPECT_EQ(refused.status, 422);
  EXPECT_EQ(problem_of(refused)["code"], "degenerate_points");
  auto bad_param = submit(c, "reconstruct", input, {{"k_max", 2}});
  EXPECT_EQ(bad_param.status, 422);
  EXPECT_EQ(problem_of(bad_param)["field"], "params.k_max");
  auto bad_angle = submit(c, "reconstruct", input, {{"facet_angle", 45}});  // the mesher terminates up to 30
  EXPECT_EQ(bad_angle.status, 422);
  EXPECT_EQ(problem_of(bad_angle)["field"], "params.facet_angle");
  auto bad_method = submit(c, "reconstruct", input, {{"contouring", "marching_cubes"}});
  EXPECT_EQ(bad_method.status, 422);
  EXPECT_EQ(problem_of(bad_method)["field"], "params.contouring");
  auto bad_denoise = submit(c, "reconstruct", input, {{"denoise", "always"}});
  EXPECT_EQ(bad_denoise.status, 422);
  EXPECT_EQ(problem_of(bad_denoise)["field"], "params.denoise");
  auto bad_fitting = submit(c, "reconstruct", input, {{"vertex_fitting", -1}});
  EXPECT_EQ(bad_fitting.status, 422);
  EXPECT_EQ(problem_of(bad_fitting)["field"], "params.vertex_fitting");
  auto bad_crease = submit(c, "reconstruct", input, {{"denoise_crease_angle", 120}});
  EXPECT_EQ(bad_crease.status, 422);
  EXPECT_EQ(problem_of(bad_crease)["field"], "params.denoise_crease_angle");
  auto tiny_crease = submit(c, "reconstruct", input, {{"denoise_crease_angle", 0.5}});
  EXPECT_EQ(tiny_crease.status, 422);  // within the schema's range, but every neighbour would drop out
  EXPECT_EQ(problem_of(tiny_crease)["field"], "params.denoise_crease_angle");
  auto huge_jets = submit(c, "reconstruct", input, {{"denoise_neighbours", 512}, {"denoise_max_scale", 4}});
  EXPECT_EQ(huge_jets.status, 422);  // within each field's range, but 2048 neighbours per jet
  EXPECT_EQ(problem_of(huge_jets)["field"], "params.denoise_max_scale");

  // The fast option: marching tetrahedra, still closed.
  std::string marching = submit_ok(c, "reconstruct", input,
                                  {{"contouring", "marching_tetrahedra"}, {"denoise", "on"}, {"denoise_crease_angle", 0}});
  json fast = wait_state(c, marching, {"succeeded", "failed"});
  ASSERT_EQ(fast["state"], "succeeded") << fast.dump();
  EXPECT_EQ(fast["statistics"]["contouring"], "marching_tetrahedra");
  EXPECT_TRUE(fast["statistics"]["denoised"].get<bool>());
  EXPECT_TRUE(fast["statistics"]["output"]["closed"].get<bool>());
}

TEST_F(Service, TetmeshJobGivesAVolumeMeshInEveryVolumeFormat) {
  start();
  auto c = daemon->client();
  Geometry cube;
  cube.surface = fixtures::unit_cube();
  std::string input = upload(c, write_geometry(cube, Format::Off));
  std::string job = submit_ok(c, "tetmesh", input, {{"size", 0.4}, {"sizing", {{"feature_size", 0.2}, {"growth", 0.5}}}});
  json done = wait_state(c, job, {"succeeded", "failed"});
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  const json& s = done["statistics"];
  EXPECT_TRUE(s["boundary"]["manifold"].get<bool>());
  EXPECT_LT(s["crease_deviation"]["max"].get<double>(), 1e-9);  // the cube's creases are straight
  EXPECT_LE(s["output"]["edge_length"]["max"].get<double>(), 0.4 * 1.2);  // the perturbation may stretch an edge to 1.2 x the size
  EXPECT_EQ(s["features"]["feature_vertices"], 8);
  EXPECT_EQ(s["features"]["creases"], 12);
  EXPECT_EQ(s["features"]["patches"], 6);
  EXPECT_GT(s["output"]["tetrahedra"].get<double>(), 20);
  EXPECT_GE(s["output"]["dihedral"]["min"].get<double>(), 10.0);
  EXPECT_EQ(s["output"]["inverted_tetrahedra"], 0);
  EXPECT_LT(s["boundary_distance"]["mean"].get<double>(), 0.005);
  EXPECT_LT(s["boundary_distance"]["hausdorff"].get<double>(), 0.25);  // about one element: see docs/tetmesh.md
  auto medit = c.request("GET", "/v1/jobs/" + job + "/result?format=mesh");
  ASSERT_EQ(medit.status, 200);
  Geometry decoded = read_geometry(medit.body);
  ASSERT_TRUE(decoded.is_volume());
  const TetMesh& tets = *decoded.volume;
  EXPECT_EQ(tets.tets.size(), s["output"]["tetrahedra"].get<std::size_t>());
  ASSERT_EQ(tets.facet_tags.size(), tets.boundary_facets.size());
  EXPECT_EQ(std::set<Index>(tets.facet_tags.begin(), tets.facet_tags.end()).size(), 6u);  // one patch a side
  ASSERT_EQ(tets.edge_tags.size(), tets.feature_edges.size());
  EXPECT_EQ(std::set<Index>(tets.edge_tags.begin(), tets.edge_tags.end()).size(), 12u);  // one crease an edge
  // The other volume formats carry the same cells: tetrahedra, boundary
  // facets by patch, crease edges by crease.
  auto vtu = c.request("GET", "/v1/jobs/" + job + "/result?format=vtu");  // written, not read, by varimesh
  ASSERT_EQ(vtu.status, 200);
  const std::size_t cells = tets.tets.size() + tets.boundary_facets.size() + tets.feature_edges.size();
  EXPECT_NE(vtu.body.find("NumberOfCells=\"" + std::to_string(cells) + "\""), std::string::npos);
  EXPECT_NE(vtu.body.find("Name=\"dimension\""), std::string::npos);
  auto msh = c.request("GET", "/v1/jobs/" + job + "/result?format=msh");
  ASSERT_EQ(msh.status, 200);
  EXPECT_EQ(msh.body.rfind("$MeshFormat\n4", 0), 0u);
  auto count = [](const std::string& text, const std::string& what) {
    std::size_t n = 0;
    for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
    return n;
  };
  EXPECT_EQ(count(msh.body, "\"crease_"), 12u);
  EXPECT_EQ(count(msh.body, "\"patch_"), 6u);
  auto boundary = c.request("GET", "/v1/jobs/" + job + "/result?format=drc");
  ASSERT_EQ(boundary.status, 200);
  const Geometry surface = read_geometry(boundary.body);
  EXPECT_EQ(surface.surface.face_count(), tets.boundary_facets.size());
  EXPECT_TRUE(is_closed_manifold(surface.surface));
  EXPECT_EQ(s["criteria"]["facet_radius_edge"], 2.0);  // the default: facets down to 14.5 degrees
  EXPECT_EQ(s["criteria"]["crease_approximation"], s["criteria"]["approximation"]);  // the default: the surface's ε
  // The perturbation's moves against its budget (a finished cube spends few).
  ASSERT_TRUE(s["perturbation"]["moves_tried"].is_number_unsigned()) << s.dump();
  EXPECT_FALSE(s["perturbation"]["out_of_moves"].get<bool>());

  // Crease edges bounded by their length alone (CGAL 5.5's edge criteria): null in the statistics.
  std::string lengths_only = submit_ok(c, "tetmesh", input, {{"size", 0.4}, {"crease_approximation", 0}});
  json lengths_done = wait_state(c, lengths_only, {"succeeded", "failed"});
  ASSERT_EQ(lengths_done["state"], "succeeded") << lengths_done.dump();
  EXPECT_TRUE(lengths_done["statistics"]["criteria"]["crease_approximation"].is_null()) << lengths_done.dump();
  auto negative = submit(c, "tetmesh", input, {{"crease_approximation", -0.1}});  // the schema's range
  EXPECT_EQ(negative.status, 422);
  EXPECT_EQ(problem_of(negative)["field"], "params.crease_approximation") << negative.body;
  auto below_rounding = submit(c, "tetmesh", input, {{"crease_approximation", 1e-15}});  // the job's own check
  EXPECT_EQ(below_rounding.status, 422);
  EXPECT_EQ(problem_of(below_rounding)["field"], "params.crease_approximation") << below_rounding.body;
  EXPECT_NEAR(s["boundary"]["facet_bound_degrees"].get<double>(), 14.4775, 1e-3);

  // CGAL's facet_angle, as the radius-edge bound of that angle.
  std::string angled = submit_ok(c, "tetmesh", input, {{"size", 0.4}, {"facet_angle", 25}});
  json angled_done = wait_state(c, angled, {"succeeded", "failed"});
  ASSERT_EQ(angled_done["state"], "succeeded") << angled_done.dump();
  const json& a = angled_done["statistics"];
  EXPECT_NEAR(a["criteria"]["facet_radius_edge"].get<double>(), 1 / (2 * std::sin(25 * M_PI / 180)), 1e-12);
  EXPECT_NEAR(a["boundary"]["facet_bound_degrees"].get<double>(), 25.0, 1e-9);
  // With the default bound this cube has 11 of its 270 facets under 25
  // degrees, the smallest at 16.9 (scratch driver); here two of 302 are left.
  EXPECT_LE(a["boundary"]["facets_under_bound"].get<double>(), 3);
  EXPECT_GT(a["boundary"]["min_angle"].get<double>(), 20);
  auto both = submit(c, "tetmesh", input, {{"facet_angle", 25}, {"facet_radius_edge", 1.5}});
  EXPECT_EQ(both.status, 422);
  EXPECT_EQ(problem_of(both)["field"], "params.facet_angle") << both.body;
  // The schema's range [1, 30] degrees (σ_f from 28.6 down to 1).
  for (double degrees : {0.5, 40.0}) {
    auto outside = submit(c, "tetmesh", input, {{"facet_angle", degrees}});
    EXPECT_EQ(outside.status, 422);
    EXPECT_EQ(problem_of(outside)["field"], "params.facet_angle") << outside.body;
  }

  // An open surface bounds no volume: refused at submission, naming the face.
  Geometry open;
  open.surface = fixtures::open_cylinder(12, 3);
  auto refused = submit(c, "tetmesh", upload(c, write_geometry(open, Format::Off)));
  EXPECT_EQ(refused.status, 422);
  EXPECT_EQ(problem_of(refused)["code"], "open_surface");
  auto tiny = submit(c, "tetmesh", input, {{"size", 1e-5}});
  EXPECT_EQ(tiny.status, 422);
  EXPECT_EQ(problem_of(tiny)["field"], "params.size");
  auto bad_edge = submit(c, "tetmesh", input, {{"sharp_edges", json::array({json::array({0, 99})})}});
  EXPECT_EQ(bad_edge.status, 422);
  EXPECT_EQ(problem_of(bad_edge)["field"], "params.sharp_edges[0]");
  auto bad_sizes = submit(c, "tetmesh", input, {{"sizing", {{"vertex_sizes", json::array({0.1, 0.2})}}}});
  EXPECT_EQ(bad_sizes.status, 422);
  EXPECT_EQ(problem_of(bad_sizes)["field"], "params.sizing.vertex_sizes");
  auto unknown = submit(c, "tetmesh", input, {{"sizing", {{"feature_sise", 0.1}}}});
  EXPECT_EQ(unknown.status, 422);
  auto bad_crease_length = submit(c, "tetmesh", input, {{"min_crease_length", -1}});
  EXPECT_EQ(bad_crease_length.status, 422);
  EXPECT_EQ(problem_of(bad_crease_length)["field"], "params.min_crease_length") << bad_crease_length.body;
  auto bad_measure = submit(c, "tetmesh", input, {{"size_measure", "volume"}});
  EXPECT_EQ(bad_measure.status, 422);
  EXPECT_EQ(problem_of(bad_measure)["field"], "params.size_measure") << bad_measure.body;
  // An index past the 32-bit range: refused by the schema (it wrapped to -1).
  auto wrapped = submit(c, "tetmesh", input, {{"sharp_edges", json::array({json::array({0, 4294967296})})}});
  EXPECT_EQ(wrapped.status, 422);
  EXPECT_EQ(problem_of(wrapped)["field"], "params.sharp_edges[0][1]") << wrapped.body;
  // An ε below rounding: refused at once (it ran to the vertex cap).
  auto exact = submit(c, "tetmesh", input, {{"approximation", 1e-300}});
  EXPECT_EQ(exact.status, 422);
  EXPECT_EQ(problem_of(exact)["field"], "params.approximation") << exact.body;
}

// Refusals found only while a job runs (a collapsed parameterization, a
// boundary refinement cannot recover) fail the job with a 422 problem that
// names the field, like the refusals at submission.
TEST_F(Service, RefusalsDuringAJobAreProblemsNamingTheField) {
  start();
  auto c = daemon->client();
  Geometry ring;
  ring.surface = fixtures::torus(5, 5);  // creases at every segment
  std::string job = submit_ok(c, "quadrangulate", upload(c, write_geometry(ring, Format::Off)),
                              {{"mode", "auto"}, {"target_quads", 100}});
  json done = wait_state(c, job, {"succeeded", "failed"});
  ASSERT_EQ(done["state"], "failed") << done.dump();
  EXPECT_EQ(done["error"]["code"], "tiling_failed");
  EXPECT_EQ(done["error"]["status"], 422);
  EXPECT_EQ(done["error"]["field"], "params.feature_angle");
  Geometry coarse;
  coarse.surface = fixtures::torus(4, 3);  // wedges of 50.8 degrees
  job = submit_ok(c, "tetmesh", upload(c, write_geometry(coarse, Format::Off)));
  done = wait_state(c, job, {"succeeded", "failed"});
  ASSERT_EQ(done["state"], "failed") << done.dump();
  EXPECT_EQ(done["error"]["code"], "unrecoverable_boundary");
  EXPECT_EQ(done["error"]["field"], "input");
}

TEST_F(Service, QuadrangulateJobTilesATorusAndReturnsQuadsAndItsParameterization) {
  start();
  auto c = daemon->client();
  constexpr int major = 24, minor = 12;
  Geometry torus;
  torus.surface = fixtures::torus(major, minor);
  std::string input = upload(c, write_geometry(torus, Format::Off));
  // The torus's two generators through vertex 0 (vertex (i, j) is i * minor + j).
  json around_axis = json::array(), around_tube = json::array();
  for (int i = 0; i <= major; ++i) around_axis.push_back((i % major) * minor);
  for (int j = 0; j <= minor; ++j) around_tube.push_back(j % minor);
  json graph = {{"meta_vertices", {0}},
                {"meta_edges", {{{"from", 0}, {"to", 0}, {"path", around_axis}, {"isolines", 16}},
                                {{"from", 0}, {"to", 0}, {"path", around_tube}, {"isolines", 6}}}}};
  std::string job = submit_ok(c, "quadrangulate", input, {{"graph", graph}});
  json done = wait_state(c, job, {"succeeded", "failed"});
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  const json& s = done["statistics"];
  EXPECT_EQ(s["output"]["faces"], 96);
  EXPECT_EQ(s["output"]["quad_fraction"], 1.0);
  EXPECT_EQ(s["output"]["irregular_vertices"], 0);
  EXPECT_EQ(s["graph"]["continuity"]["regular"], 2);
  EXPECT_EQ(s["contouring"]["broken_isolines"], 0);
  EXPECT_LT(s["distance"]["hausdorff"].get<double>(), 0.05);

  // Draco: triangles, two per quad, paired by their face label.
  auto drc = c.request("GET", "/v1/jobs/" + job + "/result?format=drc");
  ASSERT_EQ(drc.status, 200);
  Geometry decoded = read_geometry(drc.body);
  ASSERT_EQ(decoded.surface.face_labels.size(), 192u);
  std::map<Index, int> triangles_per_label;
  for (Index label : decoded.surface.face_labels) ++triangles_per_label[label];
  EXPECT_EQ(triangles_per_label.size(), 96u);
  for (const auto& [label, count] : triangles_per_label) EXPECT_EQ(count, 2) << "quad " << label;
  auto obj = c.request("GET", "/v1/jobs/" + job + "/result?format=obj");
  ASSERT_EQ(obj.status, 200);
  EXPECT_EQ(read_geometry(obj.body).surface.face_count(), 96u);
  auto uv = c.request("GET", "/v1/jobs/" + job + "/result?artifact=parameterization&format=obj");
  ASSERT_EQ(uv.status, 200);
  EXPECT_NE(uv.body.find("\nvt "), std::string::npos);
  EXPECT_NE(uv.body.find(" 1/1 "), std::string::npos);

  // Bad graphs: refused at submission with the reason and the field.
  json one_loop = graph;
  one_loop["meta_edges"].erase(1);
  auto not_disk = submit(c, "quadrangulate", input, {{"graph", one_loop}});
  EXPECT_EQ(not_disk.status, 422);
  EXPECT_NE(problem_of(not_disk)["detail"].get<std::string>().find("not a disk"), std::string::npos) << not_disk.body;
  json far = graph;
  far["meta_vertices"][0] = 100000;
  auto out_of_range = submit(c, "quadrangulate", input, {{"graph", far}});
  EXPECT_EQ(out_of_range.status, 422);
  EXPECT_EQ(problem_of(out_of_range)["field"], "params.graph.meta_vertices[0]");
  // Past the 32-bit range the id wrapped into the mesh (and a meta-edge's end to 0).
  json wrapped = far;
  wrapped["meta_vertices"][0] = 99999999999LL;
  auto wrapped_id = submit(c, "quadrangulate", input, {{"graph", wrapped}});
  EXPECT_EQ(wrapped_id.status, 422);
  EXPECT_EQ(problem_of(wrapped_id)["field"], "params.graph.meta_vertices[0]") << wrapped_id.body;
  EXPECT_NE(problem_of(wrapped_id)["detail"].get<std::string>().find("2147483647"), std::string::npos) << wrapped_id.body;
  auto bad_tag = submit(c, "quadrangulate", input,
                        {{"graph", {{"meta_vertices", {0}}, {"meta_edges", {{{"from", 0}, {"to", 0}, {"tags", {"u", "w"}}}}}}}});
  EXPECT_EQ(bad_tag.status, 422);
  auto no_graph = submit(c, "quadrangulate", input);
  EXPECT_EQ(no_graph.status, 422);
  json uncounted = graph;
  for (auto& e : uncounted["meta_edges"]) e.erase("isolines");
  auto absurd = submit(c, "quadrangulate", input, {{"graph", uncounted}, {"target_quads", 100000000}});
  EXPECT_EQ(absurd.status, 422);
  EXPECT_EQ(problem_of(absurd)["field"], "params.target_quads") << absurd.body;
  // A non-manifold input is refused at submission, naming the element.
  Geometry fan;
  fan.surface = fixtures::non_manifold_fan();
  auto non_manifold = submit(c, "quadrangulate", upload(c, write_geometry(fan, Format::Off)), {{"graph", graph}});
  EXPECT_EQ(non_manifold.status, 422) << non_manifold.body;
}

TEST_F(Service, QuadrangulateAutoModeTilesATorusWithoutAGraph) {
  start();
  auto c = daemon->client();
  std::string input = upload_torus(c);
  std::string job = submit_ok(c, "quadrangulate", input, {{"mode", "auto"}, {"target_quads", 400}});
  json done = wait_state(c, job, {"succeeded", "failed"});
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  const json& s = done["statistics"];
  EXPECT_EQ(s["output"]["quad_fraction"], 1.0);
  EXPECT_EQ(s["output"]["irregular_vertices"], 0);
  EXPECT_EQ(s["field"]["singularities"], 0);
  EXPECT_EQ(s["solve"]["flipped_triangles"], 0);
  EXPECT_EQ(s["contouring"]["non_quads_found"], 0);  // a clean tiling: nothing for the repair to do
  EXPECT_EQ(s["contouring"]["non_quads_left"], 0);
  EXPECT_GT(s["output"]["faces"].get<int>(), 300);
  EXPECT_TRUE(done["timings"]["stages"].contains("cross field")) << done["timings"].dump();
  // A graph has no place in auto mode.
  json graph = {{"meta_vertices", {0}}, {"meta_edges", {{{"from", 0}, {"to", 0}}}}};
  auto with_graph = submit(c, "quadrangulate", input, {{"mode", "auto"}, {"graph", graph}});
  EXPECT_EQ(with_graph.status, 422);
  EXPECT_EQ(problem_of(with_graph)["field"], "params.graph");
  auto bad_angle = submit(c, "quadrangulate", input, {{"mode", "auto"}, {"feature_angle", 0}});
  EXPECT_EQ(bad_angle.status, 422);
  auto bad_mode = submit(c, "quadrangulate", input, {{"mode", "automatic"}});
  EXPECT_EQ(bad_mode.status, 422);
  auto bad_sweeps = submit(c, "quadrangulate", input, {{"mode", "auto"}, {"relaxation_sweeps", -1}});
  EXPECT_EQ(bad_sweeps.status, 422);
  EXPECT_EQ(problem_of(bad_sweeps)["field"], "params.relaxation_sweeps") << bad_sweeps.body;
  auto bad_fit = submit(c, "quadrangulate", input, {{"mode", "auto"}, {"surface_fit_sweeps", 1000}});
  EXPECT_EQ(bad_fit.status, 422);
  EXPECT_EQ(problem_of(bad_fit)["field"], "params.surface_fit_sweeps") << bad_fit.body;
  // Relaxation on by default; 0 sweeps leaves the extracted tiling as it is.
  EXPECT_GT(s["untangling"]["relaxation_moves"].get<int>(), 0);
  EXPECT_GT(s["untangling"]["surface_fit_moves"].get<int>(), 0);
  std::string raw = submit_ok(c, "quadrangulate", input, {{"mode", "auto"}, {"target_quads", 400}, {"relaxation_sweeps", 0}});
  json raw_done = wait_state(c, raw, {"succeeded", "failed"});
  ASSERT_EQ(raw_done["state"], "succeeded") << raw_done.dump();
  EXPECT_EQ(raw_done["statistics"]["untangling"]["relaxation_moves"], 0);
  EXPECT_EQ(raw_done["statistics"]["output"]["faces"], s["output"]["faces"]);
}

TEST_F(Service, ApproximateJobGivesADracoMeshWithPartitionLabels) {
  start();
  auto c = daemon->client();
  std::string input = upload_torus(c);
  std::string job = submit_ok(c, "approximate", input, {{"k", 40}, {"metric", "l21"}});
  json done = wait_state(c, job, {"succeeded", "failed"});
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  const json& s = done["statistics"];
  EXPECT_EQ(s["proxies"], 40);
  EXPECT_TRUE(s["output"]["closed"].get<bool>());
  EXPECT_TRUE(s["output"]["manifold"].get<bool>());
  EXPECT_EQ(s["output"]["genus"], 1);
  EXPECT_LT(s["distance"]["hausdorff"].get<double>(), 0.1);
  EXPECT_GT(s["chord_tolerance"].get<double>(), 0.0);  // the default: from the partition's fit
  EXPECT_LE(s["chord_tolerance"].get<double>(), 0.01);
  EXPECT_TRUE(done["history"].contains("energy"));

  auto mesh = c.request("GET", "/v1/jobs/" + job + "/result");
  ASSERT_EQ(mesh.status, 200);
  Geometry decoded = read_geometry(mesh.body);
  EXPECT_EQ(decoded.surface.face_count(), s["output"]["faces"].get<std::size_t>());
  auto labels = c.request("GET", "/v1/jobs/" + job + "/result?artifact=labels&quantization=0");
  ASSERT_EQ(labels.status, 200);
  Geometry labelled = read_geometry(labels.body);
  ASSERT_EQ(labelled.surface.face_labels.size(), fixtures::torus(48, 24).face_count());
  std::set<Index> regions(labelled.surface.face_labels.begin(), labelled.surface.face_labels.end());
  EXPECT_EQ(regions.size(), 40u);

  // Bad requests are refused at submission, naming the field.
  auto both = submit(c, "approximate", input, {{"k", 10}, {"tolerance", 0.1}});
  EXPECT_EQ(both.status, 422);
  EXPECT_EQ(problem_of(both)["field"], "params");
  auto too_many = submit(c, "approximate", input, {{"k", 100000}});
  EXPECT_EQ(too_many.status, 422);
  EXPECT_EQ(problem_of(too_many)["field"], "params.k");
  Geometry fan;
  fan.surface = fixtures::non_manifold_fan();
  auto non_manifold = submit(c, "approximate", upload(c, write_geometry(fan, Format::Off)), {{"k", 1}});
  EXPECT_EQ(non_manifold.status, 422);
  EXPECT_EQ(problem_of(non_manifold)["code"], "non_manifold");
  auto not_a_flag = submit(c, "approximate", input, {{"k", 10}, {"economy", "yes"}});
  EXPECT_EQ(not_a_flag.status, 422);
  EXPECT_EQ(problem_of(not_a_flag)["field"], "params.economy");

  // Economy: the same partition, no more vertices, still closed.
  EXPECT_EQ(s["vertices_removed"], 0);
  std::string lean_job = submit_ok(c, "approximate", input, {{"k", 40}, {"metric", "l21"}, {"economy", true}});
  json lean = wait_state(c, lean_job, {"succeeded", "failed"});
  ASSERT_EQ(lean["state"], "succeeded") << lean.dump();
  const json& ls = lean["statistics"];
  EXPECT_GT(ls["vertices_removed"].get<std::size_t>(), 0u);
  EXPECT_EQ(ls["output"]["genus"], 1);
  EXPECT_LT(ls["distance"]["hausdorff"].get<double>(), 1.2 * std::max(s["distance"]["hausdorff"].get<double>(), s["chord_tolerance"].get<double>()));
  EXPECT_EQ(ls["output"]["vertices"].get<std::size_t>() + ls["vertices_removed"].get<std::size_t>(),
            s["output"]["vertices"].get<std::size_t>());
  EXPECT_TRUE(ls["output"]["closed"].get<bool>());
  EXPECT_TRUE(ls["output"]["manifold"].get<bool>());
  EXPECT_FALSE(ls.contains("vertex_fitting"));

  // Vertex fitting: the same vertices, nearer the input; not with polygons
  // (refused at submission, naming the parameter).
  std::string fitted_job = submit_ok(c, "approximate", input, {{"k", 40}, {"fit_vertices", true}});
  json fitted = wait_state(c, fitted_job, {"succeeded", "failed"});
  ASSERT_EQ(fitted["state"], "succeeded") << fitted.dump();
  const json& fs = fitted["statistics"];
  EXPECT_GE(fs["vertex_fitting"]["quadric_rounds"].get<int>() + fs["vertex_fitting"]["normal_rounds"].get<int>(), 1);
  EXPECT_LT(fs["vertex_fitting"]["sampled_distance_after"].get<double>(), fs["vertex_fitting"]["sampled_distance_before"].get<double>());
  EXPECT_EQ(fs["output"]["vertices"], s["output"]["vertices"]);
  EXPECT_LT(fs["distance"]["hausdorff"].get<double>(), s["distance"]["hausdorff"].get<double>());
  EXPECT_TRUE(fs["output"]["closed"].get<bool>());
  auto fitted_polygons = submit(c, "approximate", input, {{"k", 40}, {"fit_vertices", true}, {"output", "polygons"}});
  EXPECT_EQ(fitted_polygons.status, 422);
  EXPECT_EQ(problem_of(fitted_polygons)["code"], "fit_vertices_with_polygons");
  EXPECT_EQ(problem_of(fitted_polygons)["field"], "params.fit_vertices");
}

// The other outputs of approximate, each downloaded in the formats a client
// would ask for.
TEST_F(Service, ApproximateGivesPolygonsProxiesAndLabels) {
  start();
  auto c = daemon->client();
  std::string input = upload_torus(c);

  std::string polygons_job = submit_ok(c, "approximate", input, {{"k", 40}, {"output", "polygons"}});
  json polygons = wait_state(c, polygons_job, {"succeeded", "failed"});
  ASSERT_EQ(polygons["state"], "succeeded") << polygons.dump();
  const json& s = polygons["statistics"];
  EXPECT_TRUE(s["output"]["closed"].get<bool>());
  EXPECT_TRUE(s["output"]["manifold"].get<bool>());
  for (const char* format : {"obj", "off", "ply"}) {
    auto download = c.request("GET", "/v1/jobs/" + polygons_job + "/result?format=" + format);
    ASSERT_EQ(download.status, 200) << format;
    const Geometry g = read_geometry(download.body);
    EXPECT_EQ(g.surface.face_count(), s["output"]["faces"].get<std::size_t>()) << format;
    std::size_t polygons_over_three = 0;
    for (std::size_t f = 0; f < g.surface.face_count(); ++f) polygons_over_three += g.surface.degree(f) > 3;
    EXPECT_GT(polygons_over_three, 0u) << format << ": quads and larger convex polygons, not triangles";
    EXPECT_TRUE(is_closed_manifold(g.surface)) << format;
  }

  std::string proxies_job = submit_ok(c, "approximate", input, {{"k", 40}, {"output", "proxies"}});
  ASSERT_EQ(wait_state(c, proxies_job, {"succeeded", "failed"})["state"], "succeeded");
  auto proxies = c.request("GET", "/v1/jobs/" + proxies_job + "/result?format=ply");
  ASSERT_EQ(proxies.status, 200);
  const Geometry oriented_points = read_geometry(proxies.body);
  EXPECT_TRUE(oriented_points.is_point_set());
  EXPECT_EQ(oriented_points.surface.positions.size(), 40u);
  ASSERT_EQ(oriented_points.surface.vertex_normals.size(), 40u);
  for (const Vector3& n : oriented_points.surface.vertex_normals) EXPECT_NEAR(norm(n), 1.0, 1e-6);

  std::string labels_job = submit_ok(c, "approximate", input, {{"k", 40}, {"output", "labels"}});
  ASSERT_EQ(wait_state(c, labels_job, {"succeeded", "failed"})["state"], "succeeded");
  auto labels = c.request("GET", "/v1/jobs/" + labels_job + "/result?quantization=0");
  ASSERT_EQ(labels.status, 200);
  const Geometry labelled = read_geometry(labels.body);
  ASSERT_EQ(labelled.surface.face_labels.size(), fixtures::torus(48, 24).face_count());
  EXPECT_EQ(std::set<Index>(labelled.surface.face_labels.begin(), labelled.surface.face_labels.end()).size(), 40u);

  // Two cubes apart: each component needs a proxy.
  PolygonMesh pair = fixtures::unit_cube();
  const PolygonMesh second = fixtures::unit_cube();
  const auto offset = Index(pair.positions.size());
  for (Point3 p : second.positions) pair.positions.push_back({p[0] + 3, p[1], p[2]});
  for (std::size_t f = 0; f < second.face_count(); ++f) {
    std::vector<Index> face(second.face(f), second.face(f) + second.degree(f));
    for (Index& v : face) v += offset;
    pair.add_face(face.data(), face.size());
  }
  Geometry cubes;
  cubes.surface = pair;
  auto one_proxy = submit(c, "approximate", upload(c, write_geometry(cubes, Format::Off)), {{"k", 1}});
  EXPECT_EQ(one_proxy.status, 422);
  EXPECT_EQ(problem_of(one_proxy)["field"], "params.k") << one_proxy.body;
  EXPECT_NE(problem_of(one_proxy)["detail"].get<std::string>().find("2 connected components"), std::string::npos) << one_proxy.body;
}

TEST_F(Service, ProgressStreamsAsServerSentEvents) {
  start();
  auto c = daemon->client();
  std::string job = submit_ok(c, "_wait", upload(c, sphere_off(4)), {{"seconds", 1.0}});
  int progress = 0;
  std::vector<std::string> states;
  json end;
  std::string error;
  int code = c.stream_events("/v1/jobs/" + job + "/events", [&](const std::string& event, const std::string& data) {
    json j = json::parse(data);
    if (event == "progress") {
      ++progress;
      EXPECT_GE(j["fraction"].get<double>(), 0.0);
      EXPECT_LE(j["fraction"].get<double>(), 1.0);
    }
    if (event == "state") states.push_back(j["state"]);
    if (event == "end") end = j;
    return true;
  }, error);
  EXPECT_EQ(code, 200);
  EXPECT_GE(progress, 3);
  ASSERT_FALSE(states.empty());
  EXPECT_EQ(states.back(), "succeeded");
  EXPECT_EQ(end["state"], "succeeded");
  EXPECT_TRUE(end["figures"].contains("tick"));
  EXPECT_GE(end["history"]["tick"].size(), 3u);
}

TEST_F(Service, CancelStopsARunningJobWithinASecond) {
  start();
  auto c = daemon->client();
  std::string job = submit_ok(c, "_wait", upload(c, sphere_off(4)), {{"seconds", 60.0}});
  ASSERT_EQ(wait_state(c, job, {"running"})["state"], "running");
  auto cancelled_at = Clock::now();
  ASSERT_EQ(c.request("DELETE", "/v1/jobs/" + job).status, 200);
  json final_job = wait_state(c, job, {"cancelled", "failed", "succeeded"}, 5);
  EXPECT_EQ(final_job["state"], "cancelled");
  // Within a second of the request, plus polling slack for loaded (sanitizer) runs.
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - cancelled_at).count(), 2.0);
  EXPECT_EQ(c.request("GET", "/v1/jobs/" + job + "/result").status, 409);

  // The CLI cancels a queued job at once.
  std::string blocker = submit_ok(c, "_wait", upload(c, sphere_off(4)), {{"seconds", 60.0}});
  std::string queued = submit_ok(c, "_wait", upload(c, sphere_off(4)), {{"seconds", 60.0}});
  std::string third = submit_ok(c, "_wait", upload(c, sphere_off(4)), {{"seconds", 60.0}});
  auto r = run_cli(cli({"cancel", third}));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(json::parse(r.out)["state"], "cancelled");
  for (const auto& j : {blocker, queued}) c.request("DELETE", "/v1/jobs/" + j);
}

TEST_F(Service, AJobPastTheTimeLimitFails) {
  start({"--workers", "1", "--test-kinds", "--job-time-limit", "0.5", "--log-level", "info"});
  auto c = daemon->client();
  std::string job = submit_ok(c, "_wait", upload(c, sphere_off(4)), {{"seconds", 30.0}});
  json final_job = wait_state(c, job, {"failed", "succeeded", "cancelled"}, 10);
  EXPECT_EQ(final_job["state"], "failed");
  EXPECT_EQ(final_job["error"]["code"], "time_limit");
  // The job's log lines carry the request id of its submission.
  std::istringstream log(daemon->log());
  std::string submit_id;
  std::set<std::string> job_line_ids;
  for (std::string line; std::getline(log, line);) {
    json entry = json::parse(line, nullptr, false);
    ASSERT_FALSE(entry.is_discarded()) << "not a JSON log line: " << line;
    if (entry["msg"] == "request" && entry["method"] == "POST" && entry["path"] == "/v1/jobs")
      submit_id = entry["request_id"];
    if (entry.value("job", "") == job) job_line_ids.insert(entry.value("request_id", ""));
  }
  ASSERT_FALSE(submit_id.empty());
  EXPECT_EQ(job_line_ids, std::set<std::string>{submit_id});
}

TEST_F(Service, Kill9ThenRestartKeepsResultsAndFinishesQueuedJobs) {
  start({"--workers", "1", "--test-kinds"});
  auto c = daemon->client();
  std::string input = upload(c, sphere_off(8));
  std::string done = submit_ok(c, "inspect", input);
  ASSERT_EQ(wait_state(c, done, {"succeeded"})["state"], "succeeded");
  auto before = c.request("GET", "/v1/jobs/" + done + "/result?format=ply");
  ASSERT_EQ(before.status, 200);

  std::string running = submit_ok(c, "_wait", input, {{"seconds", 1.5}});
  std::string queued = submit_ok(c, "inspect", input);
  ASSERT_EQ(wait_state(c, running, {"running"})["state"], "running");
  EXPECT_EQ(status(c, queued)["state"], "queued");
  daemon->kill9();

  ASSERT_TRUE(daemon->start()) << daemon->log();
  auto c2 = daemon->client();
  auto after = c2.request("GET", "/v1/jobs/" + done + "/result?format=ply");
  ASSERT_EQ(after.status, 200);
  EXPECT_EQ(after.body, before.body);
  json r1 = wait_state(c2, running, {"succeeded", "failed"});
  EXPECT_EQ(r1["state"], "succeeded");
  EXPECT_EQ(r1["attempts"], 2);
  EXPECT_EQ(wait_state(c2, queued, {"succeeded", "failed"})["state"], "succeeded");
}

TEST_F(Service, SigtermDrainsAndRequeuesInterruptedWork) {
  start({"--workers", "1", "--test-kinds", "--drain-seconds", "0.2"});
  auto c = daemon->client();
  std::string input = upload(c, sphere_off(4));
  std::string job = submit_ok(c, "_wait", input, {{"seconds", 1.0}});
  std::string queued = submit_ok(c, "inspect", input);
  ASSERT_EQ(wait_state(c, job, {"running"})["state"], "running");
  auto terminated_at = Clock::now();
  EXPECT_EQ(daemon->terminate(), 0) << daemon->log();
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - terminated_at).count(), 3.0);  // grace is 0.2 s
  ASSERT_TRUE(daemon->start()) << daemon->log();
  auto c2 = daemon->client();
  json resumed = wait_state(c2, job, {"succeeded", "failed", "cancelled"});
  EXPECT_EQ(resumed["state"], "succeeded");
  EXPECT_EQ(resumed["attempts"], 1);  // a graceful interruption is not a failed attempt
  json second = wait_state(c2, queued, {"succeeded", "failed", "cancelled"});
  EXPECT_EQ(second["state"], "succeeded");
  EXPECT_EQ(second["attempts"], 1);  // it did not start while the first daemon drained
}

TEST_F(Service, ASecondDaemonCannotShareTheDataDirectory) {
  start();
  Daemon second(dir, {"--workers", "1"});
  EXPECT_FALSE(second.start());
  EXPECT_NE(second.log().find("in use by another varimeshd"), std::string::npos) << second.log();
  EXPECT_EQ(daemon->client().request("GET", "/healthz").status, 200);
}

TEST_F(Service, HostileConnectionsGetAnswersOrAreClosed) {
  start({"--workers", "1", "--max-upload-bytes", "1000", "--idle-timeout", "1"});
  // A chunked upload past the limit: 413 without reading the rest.
  std::string chunked = "POST /v1/inputs HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n";
  for (int i = 0; i < 5; ++i) chunked += "3e8\r\n" + std::string(1000, 'a') + "\r\n";
  EXPECT_NE(raw_exchange(daemon->port(), chunked).find("413"), std::string::npos);
  // An oversized header: 431.
  std::string huge = "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + std::string(70000, 'b') + "\r\n\r\n";
  EXPECT_NE(raw_exchange(daemon->port(), huge).find("431"), std::string::npos);
  // Garbage: 400.
  EXPECT_NE(raw_exchange(daemon->port(), "NOT HTTP AT ALL\r\n\r\n").find("400"), std::string::npos);
  // A deeply nested JSON body: 400, and the daemon lives on.
  std::string deep = std::string(20000, '[') + std::string(20000, ']');
  auto c = daemon->client();
  auto nested = c.request("POST", "/v1/jobs", R"({"kind":"inspect","input":"x","params":)" + deep + "}", "application/json");
  EXPECT_EQ(nested.status, 400);
  // Silent connections are closed after the idle timeout and take no slot for ever.
  auto opened = Clock::now();
  EXPECT_EQ(raw_exchange(daemon->port(), "", 10), "");
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - opened).count(), 5.0);
  EXPECT_EQ(c.request("GET", "/healthz").status, 200);
}

TEST_F(Service, ErrorsAreProblemDetailsNamingTheField) {
  start({"--workers", "1", "--test-kinds", "--max-upload-bytes", "100000", "--max-queue", "2"});
  auto c = daemon->client();

  auto malformed = c.request("POST", "/v1/jobs", "{not json", "application/json");
  EXPECT_EQ(malformed.status, 400);
  EXPECT_EQ(problem_of(malformed)["code"], "malformed_json");

  EXPECT_EQ(problem_of(c.request("GET", "/v1/jobs/job_doesnotexist")).value("status", 0), 404);
  EXPECT_EQ(c.request("GET", "/v1/nothing").status, 404);
  EXPECT_EQ(c.request("PUT", "/v1/jobs").status, 405);

  auto big = c.request("POST", "/v1/inputs", std::string(200000, ' '), "application/octet-stream");
  EXPECT_EQ(big.status, 413);
  EXPECT_EQ(problem_of(big)["code"], "too_large");

  // A bad file is refused at upload with the line at fault.
  auto nan = c.request("POST", "/v1/inputs", "OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n", "application/octet-stream");
  EXPECT_EQ(nan.status, 422);
  json p = problem_of(nan);
  EXPECT_EQ(p["line"], 4) << nan.body;
  auto range = c.request("POST", "/v1/inputs", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "application/octet-stream");
  EXPECT_EQ(range.status, 422);
  EXPECT_EQ(problem_of(range)["code"], "index_out_of_range");
  // Finite coordinates whose areas overflow (they crashed the approximate job).
  auto huge = c.request("POST", "/v1/inputs", "OFF\n3 1 0\n0 0 0\n1e200 0 0\n0 1 0\n3 0 1 2\n", "application/octet-stream");
  EXPECT_EQ(huge.status, 422);
  EXPECT_EQ(problem_of(huge)["code"], "coordinate_out_of_range");
  EXPECT_EQ(problem_of(huge)["element"], 1) << huge.body;

  std::string input = upload(c, sphere_off(4));
  auto bad_param = submit(c, "inspect", input, {{"max_findings", -3}});
  EXPECT_EQ(bad_param.status, 422);
  EXPECT_EQ(problem_of(bad_param)["field"], "params.max_findings");
  auto unknown_param = submit(c, "inspect", input, {{"colour", "red"}});
  EXPECT_EQ(problem_of(unknown_param)["field"], "params.colour");
  auto bad_kind = submit(c, "transmogrify", input);
  EXPECT_EQ(problem_of(bad_kind)["field"], "kind");
  // Echoed quoted as JSON: a NUL shows escaped instead of cutting the detail.
  auto nul_kind = submit(c, std::string("inspect\0x", 9), input);
  EXPECT_NE(problem_of(nul_kind)["detail"].get<std::string>().find(R"("inspect\u0000x" (known: )"), std::string::npos)
      << nul_kind.body;
  auto bad_input = submit(c, "inspect", "in_missing");
  EXPECT_EQ(problem_of(bad_input)["field"], "input");

  // The queue holds two; a third waiting job is refused with Retry-After.
  std::vector<std::string> jobs;
  jobs.push_back(submit_ok(c, "_wait", input, {{"seconds", 30.0}}));
  ASSERT_EQ(wait_state(c, jobs[0], {"running"})["state"], "running");
  jobs.push_back(submit_ok(c, "_wait", input, {{"seconds", 30.0}}));
  jobs.push_back(submit_ok(c, "_wait", input, {{"seconds", 30.0}}));
  auto full = submit(c, "_wait", input, {{"seconds", 30.0}});
  EXPECT_EQ(full.status, 503);
  EXPECT_FALSE(full.header("retry-after").empty());
  EXPECT_EQ(problem_of(full)["code"], "queue_full");
  for (const auto& j : jobs) EXPECT_EQ(c.request("DELETE", "/v1/jobs/" + j).status, 200);

  // The CLI prints the problem detail and exits non-zero.
  auto r = run_cli(cli({"status", "job_doesnotexist"}));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("no job"), std::string::npos) << r.err;
  auto cli_param = run_cli(cli({"submit", "inspect", "/dev/null", "--param", "max_findings=lots"}));
  EXPECT_NE(cli_param.exit_code, 0);
  EXPECT_NE(cli_param.err.find("max_findings"), std::string::npos) << cli_param.err;
}

TEST_F(Service, ThirtyTwoClientsSubmitTwoHundredJobsAndNoneIsLost) {
  start({"--workers", "2", "--max-queue", "64"});
  std::string mesh = sphere_off(6);
  constexpr int clients = 32, jobs_per_client = 200 / clients + 1;  // 7 each, 224 jobs
  std::vector<std::vector<std::string>> ids(clients);
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < clients; ++t)
    threads.emplace_back([&, t] {
      auto c = daemon->client();
      auto up = c.request("POST", "/v1/inputs", mesh, "application/octet-stream");
      if (up.status != 201) { ++failures; return; }
      std::string input = json::parse(up.body)["id"];
      for (int j = 0; j < jobs_per_client; ++j) {
        for (int attempt = 0; attempt < 600; ++attempt) {
          auto r = submit(c, "inspect", input, {{"self_intersections", j % 2 == 0}});
          if (r.status == 202) { ids[t].push_back(json::parse(r.body)["id"]); break; }
          if (r.status != 503) { ++failures; break; }
          std::this_thread::sleep_for(std::chrono::milliseconds(100));
        }
      }
    });
  for (auto& t : threads) t.join();
  ASSERT_EQ(failures, 0);
  auto c = daemon->client();
  std::set<std::string> all;
  for (const auto& list : ids) all.insert(list.begin(), list.end());
  ASSERT_EQ(all.size(), size_t(clients * jobs_per_client));
  for (const auto& id : all) ASSERT_EQ(wait_state(c, id, {"succeeded", "failed"}, 120)["state"], "succeeded") << id;
  // Paging through the list sees every job exactly once.
  std::set<std::string> listed;
  std::string target = "/v1/jobs?limit=50";
  for (int page = 0; page < 20; ++page) {
    json p = json::parse(c.request("GET", target).body);
    for (const auto& j : p["jobs"]) EXPECT_TRUE(listed.insert(j["id"].get<std::string>()).second);
    if (p["next"].is_null()) break;
    target = "/v1/jobs?limit=50&before=" + p["next"].dump();
  }
  EXPECT_EQ(listed, all);
  auto metrics = c.request("GET", "/metrics");
  EXPECT_NE(metrics.body.find("varimesh_jobs{state=\"succeeded\"} " + std::to_string(all.size())), std::string::npos);
  EXPECT_NE(metrics.body.find("varimesh_queue_depth 0"), std::string::npos);
}

TEST_F(Service, TokensSeparateOwnersAndAreRequired) {
  fs::path tokens = dir / "tokens";
  write_text(tokens, "# two users\nalpha-secret alice\nbeta-secret bob\n");
  start({"--workers", "1", "--tokens-file", tokens.string()});
  auto anonymous = daemon->client();
  auto denied = anonymous.request("GET", "/v1/jobs");
  EXPECT_EQ(denied.status, 401);
  EXPECT_EQ(problem_of(denied)["code"], "unauthorized");
  EXPECT_EQ(daemon->client("wrong").request("GET", "/v1/jobs").status, 401);
  EXPECT_EQ(anonymous.request("GET", "/healthz").status, 200);

  auto alice = daemon->client("alpha-secret"), bob = daemon->client("beta-secret");
  std::string input = upload(alice, sphere_off(4));
  std::string job = submit_ok(alice, "inspect", input);
  EXPECT_EQ(bob.request("GET", "/v1/jobs/" + job).status, 404);
  EXPECT_EQ(bob.request("GET", "/v1/inputs/" + input).status, 404);
  EXPECT_EQ(submit(bob, "inspect", input).status, 422);
  EXPECT_EQ(wait_state(alice, job, {"succeeded"})["state"], "succeeded");
  EXPECT_EQ(bob.request("GET", "/v1/jobs/" + job + "/result").status, 404);
  EXPECT_EQ(bob.request("DELETE", "/v1/jobs/" + job).status, 404);
  std::string error;
  EXPECT_EQ(bob.stream_events("/v1/jobs/" + job + "/events", [](const std::string&, const std::string&) { return true; }, error), 404);
  EXPECT_EQ(status(alice, job)["state"], "succeeded");
  EXPECT_EQ(daemon->client("BEARER alpha-secret").request("GET", "/v1/jobs").status, 401);  // token, not a scheme
  EXPECT_TRUE(json::parse(bob.request("GET", "/v1/jobs").body)["jobs"].empty());
}

TEST_F(Service, RefusesNonLoopbackWithoutTokens) {
  daemon = std::make_unique<Daemon>(dir, std::vector<std::string>{"--bind", "0.0.0.0"});
  EXPECT_FALSE(daemon->start());
  EXPECT_NE(daemon->log().find("refusing"), std::string::npos) << daemon->log();
}

TEST_F(Service, HealthReadinessAndOpenApiAreServed) {
  start();
  auto c = daemon->client();
  EXPECT_EQ(c.request("GET", "/healthz").status, 200);
  EXPECT_EQ(c.request("GET", "/readyz").status, 200);
  auto doc = c.request("GET", "/v1/openapi.yaml");
  EXPECT_EQ(doc.status, 200);
  EXPECT_EQ(doc.body.rfind("openapi: 3.1", 0), 0u);
  auto kinds = json::parse(c.request("GET", "/v1/kinds").body);
  bool has_inspect = false;
  for (const auto& k : kinds["kinds"]) has_inspect = has_inspect || k["name"] == "inspect";
  EXPECT_TRUE(has_inspect);
  EXPECT_EQ(run_cli(cli({"health"})).exit_code, 0);
}

// Every flag the deployment files pass to varimeshd must exist.
TEST(Deploy, EveryFlagUsedInDeploymentFilesExists) {
  auto help = run_program(VARIMESHD_PATH, {"--help"});
  ASSERT_EQ(help.exit_code, 0);
  std::set<std::string> known;
  std::regex flag_in_help(R"(--([a-z][a-z0-9-]*))");
  for (std::sregex_iterator it(help.out.begin(), help.out.end(), flag_in_help), end; it != end; ++it)
    known.insert((*it)[1]);
  ASSERT_TRUE(known.count("data-dir"));
  // The deployment files pass daemon flags as quoted list items ("--port", "8080");
  // unquoted flags there belong to docker itself (COPY --from, HEALTHCHECK --interval).
  std::regex flag_in_file(R"re("--([a-z][a-z0-9-]*)")re");
  std::regex env_in_file(R"(VARIMESH_([A-Z_]+))");
  int files = 0, flags = 0;
  for (const auto& entry : fs::recursive_directory_iterator(fs::path(VARIMESH_SOURCE_DIR) / "deploy")) {
    if (!entry.is_regular_file()) continue;
    ++files;
    std::ifstream in(entry.path());
    std::string text((std::istreambuf_iterator<char>(in)), {});
    for (std::sregex_iterator it(text.begin(), text.end(), flag_in_file), end; it != end; ++it) {
      ++flags;
      EXPECT_TRUE(known.count((*it)[1])) << entry.path() << " uses unknown flag --" << (*it)[1];
    }
    for (std::sregex_iterator it(text.begin(), text.end(), env_in_file), end; it != end; ++it) {
      std::string name = (*it)[1];
      std::string flag;
      for (char ch : name) flag += ch == '_' ? '-' : char(std::tolower(static_cast<unsigned char>(ch)));
      EXPECT_TRUE(known.count(flag) || name == "TOKENS" || name == "SERVER" || name == "TOKEN")
          << entry.path() << " uses unknown variable VARIMESH_" << name;
    }
  }
  EXPECT_GE(files, 3);
  EXPECT_GT(flags, 0);
}

}  // namespace
}  // namespace varimesh::testing
