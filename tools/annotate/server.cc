// The libsoup-3.0 server of aam-annotate. Requests are handled on the GLib
// main loop's thread; proposals, suggestions and frame extraction run on a
// worker thread (the request is paused meanwhile), and Proposer::Update on
// an updater thread after saves, so no request waits for a model build.
#include "server.h"

#include <glib-unix.h>
#include <sys/stat.h>
#include <gst/gst.h>
#include <libsoup/soup.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "aam/model.h"
#include "folder.h"
#include "proposer.h"
#include "tool_common.h"
#include "web_assets.h"

namespace aam::annotate {

const char* const kServeUsage =
    "usage: aam-annotate [serve] FOLDER|VIDEO|URI [options]\n"
    "  Serves a page at http://127.0.0.1:PORT/ to place the landmarks of each image of\n"
    "  FOLDER (saved as NAME.asf and NAME.pts beside each image, atomically, as you edit).\n"
    "  A VIDEO (file or URI) is decoded through GStreamer; its frames are written as\n"
    "  frame_NNNNN.png into VIDEO.frames/ beside it (or --frames-dir) and annotated there.\n"
    "  --model SEED        a seed model for the proposals (a .aam path or a short name: face)\n"
    "  --template FILE     the landmark template: aam-template.json, an .asf or a .pts\n"
    "                      (default: FOLDER/aam-template.json, else the first .asf/.pts\n"
    "                      there, else the seed model's points, else the first save)\n"
    "  --port N            (default 8765, or the next free port; 0 = any free port)\n"
    "  --every N           video: every Nth frame (default: one frame a second)\n"
    "  --frames LIST       video: these frames instead (e.g. 0,50,100 or 0-9 or 0,25,...,200)\n"
    "  --frames-dir DIR    video: where the frames go (default VIDEO.frames beside the video)\n"
    "  --max-body BYTES    the largest request body accepted (default 4194304)\n"
    "  Only FOLDER is read and written; the server answers only on 127.0.0.1.\n";

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr int kDefaultPort = 8765;
constexpr int kPortsTried = 20;

std::string Dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

// The mesh drawn over the image when neither the seed model nor an interim
// model gives one: the Delaunay triangulation of an annotated shape.
std::vector<std::array<int, 3>> Delaunay(const Shape& shape) {
  std::vector<std::array<int, 3>> triangles;
  if (shape.cols() < 3) return triangles;
  const double x0 = shape.row(0).minCoeff() - 10, y0 = shape.row(1).minCoeff() - 10;
  const double x1 = shape.row(0).maxCoeff() + 10, y1 = shape.row(1).maxCoeff() + 10;
  cv::Subdiv2D subdiv(cv::Rect(static_cast<int>(std::floor(x0)), static_cast<int>(std::floor(y0)),
                               static_cast<int>(std::ceil(x1 - x0)) + 1, static_cast<int>(std::ceil(y1 - y0)) + 1));
  std::map<std::pair<long, long>, int> index_of;
  for (int i = 0; i < shape.cols(); ++i) {
    const cv::Point2f p(static_cast<float>(shape(0, i)), static_cast<float>(shape(1, i)));
    const auto key = std::make_pair(std::lround(p.x * 64), std::lround(p.y * 64));
    if (index_of.count(key)) continue;  // coincident points: one vertex
    index_of[key] = i;
    subdiv.insert(p);
  }
  std::vector<cv::Vec6f> list;
  subdiv.getTriangleList(list);
  for (const cv::Vec6f& t : list) {
    std::array<int, 3> tri{};
    bool ok = true;
    for (int k = 0; k < 3 && ok; ++k) {
      auto it = index_of.find({std::lround(t[2 * k] * 64), std::lround(t[2 * k + 1] * 64)});
      ok = it != index_of.end();
      if (ok) tri[k] = it->second;
    }
    if (ok) triangles.push_back(tri);
  }
  return triangles;
}

// "every frame", "every 2nd frame", "every 25th frame".
std::string EveryNth(int n) {
  if (n == 1) return "every frame";
  const int last = n % 10, tens = n % 100;
  const char* suffix = tens >= 11 && tens <= 13 ? "th" : last == 1 ? "st" : last == 2 ? "nd" : last == 3 ? "rd" : "th";
  return "every " + std::to_string(n) + suffix + " frame";
}

json PointsJson(const Shape& s) {
  json pts = json::array();
  for (int i = 0; i < s.cols(); ++i) pts.push_back({s(0, i), s(1, i)});
  return pts;
}

// A request answered with an HTTP status and a JSON error.
struct HttpError {
  int status;
  std::string message;
};

class Server {
 public:
  explicit Server(const ServerOptions& options);
  ~Server();
  int Run();

 private:
  struct Job {
    std::function<void()> work;
  };
  struct Pending;

  static void OnEarly(SoupServer*, SoupServerMessage* msg, const char*, GHashTable*, gpointer self);
  static void OnRequest(SoupServer*, SoupServerMessage* msg, const char*, GHashTable* query, gpointer self);
  void Handle(SoupServerMessage* msg, GHashTable* query);
  void CheckOrigin(SoupServerMessage* msg) const;
  json StateJson();
  void Reply(SoupServerMessage* msg, int status, const json& body);
  void ReplyBytes(SoupServerMessage* msg, int status, const char* type, const std::string& bytes);
  // Runs `work` on the worker thread and answers `msg` with its result.
  void Defer(SoupServerMessage* msg, std::function<std::pair<int, json>()> work);
  void WorkerLoop();
  void UpdaterLoop();
  void RequestUpdate();
  json ParseBody(SoupServerMessage* msg) const;

  ServerOptions options_;
  bool video_ = false;
  std::string video_uri_;
  ExtractionResult extraction_;
  std::unique_ptr<AnnotatedFolder> folder_;
  std::optional<Model> seed_;
  std::string seed_name_;
  std::vector<std::array<int, 3>> seed_triangles_;
  std::unique_ptr<Proposer> proposer_;

  std::mutex mesh_mutex_;
  std::vector<std::array<int, 3>> mesh_;  // from the seed or an annotated shape
  std::atomic<int> generation_{0};        // interim-model updates finished
  std::atomic<bool> updating_{false};

  std::mutex cache_mutex_;
  std::map<std::string, std::pair<int, json>> proposal_cache_;  // name -> (generation, proposal)

  GMainContext* context_ = nullptr;
  GMainLoop* loop_ = nullptr;
  SoupServer* soup_ = nullptr;
  int port_ = 0;

  std::mutex jobs_mutex_;
  std::condition_variable jobs_cv_;
  std::deque<Job> jobs_;
  bool stopping_ = false;
  std::thread worker_;

  std::mutex update_mutex_;
  std::condition_variable update_cv_;
  bool update_wanted_ = false;
  std::thread updater_;
};

// A paused request waiting for the worker; `gone` when its client left.
struct Server::Pending {
  Server* server;
  SoupServerMessage* msg;
  bool gone = false;
  int status = 500;
  json body;
};

Server::Server(const ServerOptions& options) : options_(options) {
  struct stat st {};
  const bool is_dir = ::stat(options_.input.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
  std::string folder = options_.input;
  if (!is_dir) {
    video_ = true;
    video_uri_ = VideoUri(options_.input);  // throws for a missing file
    folder = options_.frames_folder.empty() ? DefaultFramesFolder(options_.input) : options_.frames_folder;
    bool has_frames = false;
    std::error_code ec;
    if (fs::is_directory(folder, ec))
      for (fs::directory_iterator it(folder, ec), end; !ec && it != end && !has_frames; it.increment(ec))
        has_frames = it->path().extension() == ".png";
    if (has_frames && !options_.selection_given) {
      std::fprintf(stderr, "aam-annotate: using the frames already in %s (give --every or --frames to extract more)\n",
                   folder.c_str());
    } else {
      std::fprintf(stderr, "aam-annotate: extracting frames of %s into %s ...\n", options_.input.c_str(), folder.c_str());
      extraction_ = ExtractFrames(options_.input, folder, options_.selection);
      if (extraction_.every > 0)
        std::fprintf(stderr, "aam-annotate: %d frames decoded (%.3g fps); %s%s: %zu new\n",
                     extraction_.frames_decoded, extraction_.fps, EveryNth(extraction_.every).c_str(),
                     options_.selection.every > 0 ? "" : " (one a second)", extraction_.written.size());
      else
        std::fprintf(stderr, "aam-annotate: %d frames decoded; %zu picked frames new\n", extraction_.frames_decoded,
                     extraction_.written.size());
    }
  }
  folder_ = std::make_unique<AnnotatedFolder>(folder, options_.template_path);
  if (!options_.model.empty()) {
    const std::string path = ResolveModelPath(options_.model);
    Model model = Model::Load(path);
    seed_name_ = fs::path(path).filename().string();
    const LandmarkTemplate t = folder_->landmark_template();
    if (t.num_points == 0) {
      LandmarkTemplate from_model;
      from_model.num_points = model.num_points();
      for (int i = 0; i < model.num_points(); ++i) from_model.paths.push_back({{i}, false});
      from_model.source = "the seed model " + seed_name_ + " (no paths: a model has none)";
      from_model.paths_known = false;
      from_model.topology.resize(model.num_points());
      for (int i = 0; i < model.num_points(); ++i) from_model.topology[i] = {i, kPointOpenPath, i, i};
      folder_->AdoptTemplateIfUndefined(from_model);
    }
    if (folder_->landmark_template().num_points != model.num_points()) {
      std::fprintf(stderr, "aam-annotate: warning: the seed model %s has %d points, the template %d: not used\n",
                   path.c_str(), model.num_points(), folder_->landmark_template().num_points);
    } else {
      seed_triangles_ = model.triangles();
      seed_ = std::move(model);
    }
  }
  mesh_ = seed_triangles_;
  proposer_ = std::make_unique<Proposer>(seed_);
}

Server::~Server() {
  {
    std::lock_guard<std::mutex> lock(jobs_mutex_);
    stopping_ = true;
  }
  jobs_cv_.notify_all();
  {
    std::lock_guard<std::mutex> lock(update_mutex_);
    update_wanted_ = false;
  }
  update_cv_.notify_all();
  if (worker_.joinable()) worker_.join();
  if (updater_.joinable()) updater_.join();
  if (soup_) g_object_unref(soup_);
  if (loop_) g_main_loop_unref(loop_);
}

void Server::RequestUpdate() {
  {
    std::lock_guard<std::mutex> lock(update_mutex_);
    update_wanted_ = true;
  }
  update_cv_.notify_one();
}

void Server::UpdaterLoop() {
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(update_mutex_);
      update_cv_.wait(lock, [&] { return update_wanted_ || stopping_; });
      if (stopping_) return;
      update_wanted_ = false;
    }
    updating_ = true;
    std::vector<Annotated> annotated;
    for (auto& [image, shape] : folder_->AllAnnotated()) annotated.push_back({image, shape});
    try {
      proposer_->Update(annotated);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "aam-annotate: warning: the interim model could not be rebuilt: %s\n", e.what());
    }
    if (seed_triangles_.empty() && !annotated.empty()) {
      // The interim model's own mesh once there is one, so the page shows
      // the triangles the model is built on.
      const std::optional<Model> interim = proposer_->interim_model();
      std::lock_guard<std::mutex> lock(mesh_mutex_);
      mesh_ = interim && interim->num_points() == static_cast<int>(annotated.front().shape.cols())
                  ? interim->triangles()
                  : Delaunay(annotated.front().shape);
    }
    ++generation_;
    updating_ = false;
  }
}

void Server::WorkerLoop() {
  for (;;) {
    Job job;
    {
      std::unique_lock<std::mutex> lock(jobs_mutex_);
      jobs_cv_.wait(lock, [&] { return !jobs_.empty() || stopping_; });
      if (stopping_) return;
      job = std::move(jobs_.front());
      jobs_.pop_front();
    }
    job.work();
  }
}

void Server::Defer(SoupServerMessage* msg, std::function<std::pair<int, json>()> work) {
  auto* pending = new Pending{this, msg};
  g_object_ref(msg);
  g_signal_connect(msg, "finished", G_CALLBACK(+[](SoupServerMessage*, gpointer p) {
                     static_cast<Pending*>(p)->gone = true;
                   }),
                   pending);
  soup_server_message_pause(msg);
  std::lock_guard<std::mutex> lock(jobs_mutex_);
  jobs_.push_back({[pending, work = std::move(work)] {
    try {
      std::tie(pending->status, pending->body) = work();
    } catch (const FolderError& e) {
      pending->status = e.status();
      pending->body = {{"error", e.what()}};
    } catch (const std::exception& e) {
      pending->status = 500;
      pending->body = {{"error", e.what()}};
    }
    // Back on the main loop's thread: libsoup is not thread-safe.
    g_main_context_invoke(pending->server->context_, +[](gpointer p) -> gboolean {
      auto* done = static_cast<Pending*>(p);
      g_signal_handlers_disconnect_matched(done->msg, G_SIGNAL_MATCH_DATA, 0, 0, nullptr, nullptr, done);
      if (!done->gone) {
        done->server->Reply(done->msg, done->status, done->body);
        soup_server_message_unpause(done->msg);
      }
      g_object_unref(done->msg);
      delete done;
      return G_SOURCE_REMOVE;
    }, pending);
  }});
  jobs_cv_.notify_one();
}

void Server::Reply(SoupServerMessage* msg, int status, const json& body) {
  ReplyBytes(msg, status, "application/json", Dump(body));
}

void Server::ReplyBytes(SoupServerMessage* msg, int status, const char* type, const std::string& bytes) {
  soup_server_message_set_status(msg, static_cast<guint>(status), nullptr);
  SoupMessageHeaders* headers = soup_server_message_get_response_headers(msg);
  soup_message_headers_replace(headers, "Cache-Control", "no-store");
  soup_message_headers_replace(headers, "X-Content-Type-Options", "nosniff");
  soup_message_headers_replace(headers, "Content-Security-Policy",
                               "default-src 'self'; img-src 'self' blob:; style-src 'self'; script-src 'self'");
  soup_server_message_set_response(msg, type, SOUP_MEMORY_COPY, bytes.data(), bytes.size());
}

// Only pages this server served may use it: the Host must be this server
// (against DNS rebinding) and a browser's Origin, when sent, too (against
// other sites posting to 127.0.0.1).
void Server::CheckOrigin(SoupServerMessage* msg) const {
  SoupMessageHeaders* headers = soup_server_message_get_request_headers(msg);
  const char* host = soup_message_headers_get_one(headers, "Host");
  const std::string port = std::to_string(port_);
  const std::string h = host ? host : "";
  if (h != "127.0.0.1:" + port && h != "localhost:" + port)
    throw HttpError{403, "Host '" + h + "' is not this server (it answers http://127.0.0.1:" + port + "/ only)"};
  if (const char* origin = soup_message_headers_get_one(headers, "Origin")) {
    const std::string o = origin;
    if (o != "http://127.0.0.1:" + port && o != "http://localhost:" + port)
      throw HttpError{403, "requests from the page of '" + o + "' are refused"};
  }
}

void Server::OnEarly(SoupServer*, SoupServerMessage* msg, const char*, GHashTable*, gpointer self) {
  auto* server = static_cast<Server*>(self);
  SoupMessageHeaders* headers = soup_server_message_get_request_headers(msg);
  // Refused from the headers, before any of the body is read (whatever the
  // method: libsoup would read a GET's body too).
  const SoupEncoding encoding = soup_message_headers_get_encoding(headers);
  if (encoding != SOUP_ENCODING_CONTENT_LENGTH && encoding != SOUP_ENCODING_NONE) {
    server->Reply(msg, 411, {{"error", "a request body needs a Content-Length (chunked bodies are refused)"}});
    return;
  }
  const goffset length = encoding == SOUP_ENCODING_NONE ? 0 : soup_message_headers_get_content_length(headers);
  if (length > static_cast<goffset>(server->options_.max_body_bytes)) {
    server->Reply(msg, 413, {{"error", "the request body of " + std::to_string(length) + " bytes is above the limit of " +
                                           std::to_string(server->options_.max_body_bytes) + " bytes (--max-body)"}});
    // libsoup still reads the body a client sends without waiting for
    // "100 Continue": discard it as it comes instead of keeping it, and
    // close the connection after the answer.
    soup_message_body_set_accumulate(soup_server_message_get_request_body(msg), FALSE);
    soup_message_headers_replace(soup_server_message_get_response_headers(msg), "Connection", "close");
  }
}

void Server::OnRequest(SoupServer*, SoupServerMessage* msg, const char*, GHashTable* query, gpointer self) {
  auto* server = static_cast<Server*>(self);
  if (soup_server_message_get_status(msg) >= 400) return;  // refused by OnEarly
  try {
    server->Handle(msg, query);
  } catch (const HttpError& e) {
    server->Reply(msg, e.status, {{"error", e.message}});
  } catch (const FolderError& e) {
    server->Reply(msg, e.status(), {{"error", e.what()}});
  } catch (const std::exception& e) {
    server->Reply(msg, 500, {{"error", e.what()}});
  }
}

json Server::ParseBody(SoupServerMessage* msg) const {
  SoupMessageHeaders* headers = soup_server_message_get_request_headers(msg);
  const char* type = soup_message_headers_get_content_type(headers, nullptr);
  if (!type || std::string(type) != "application/json")
    throw HttpError{415, "the request body must be Content-Type: application/json"};
  SoupMessageBody* body = soup_server_message_get_request_body(msg);
  GBytes* bytes = soup_message_body_flatten(body);
  gsize size = 0;
  const char* data = static_cast<const char*>(g_bytes_get_data(bytes, &size));
  std::string text(data ? data : "", size);
  g_bytes_unref(bytes);
  if (text.size() > options_.max_body_bytes)
    throw HttpError{413, "the request body is above the limit of " + std::to_string(options_.max_body_bytes) + " bytes"};
  try {
    return json::parse(text);
  } catch (const json::exception& e) {
    throw HttpError{400, std::string("malformed JSON in the request body: ") + e.what()};
  }
}

// The path's segments. libsoup hands the path over percent-decoded (a
// request whose escapes do not decode, e.g. %00, is refused before it gets
// here), so it is split, not decoded again: a name with a literal '%' stays
// itself. Names are looked up among the listed images, so no segment can
// reach anything else.
std::vector<std::string> PathSegments(const char* path_text) {
  std::vector<std::string> segments;
  const std::string path = path_text ? path_text : "/";
  size_t begin = path.empty() || path[0] != '/' ? 0 : 1;
  while (begin <= path.size()) {
    const size_t end = std::min(path.find('/', begin), path.size());
    segments.push_back(path.substr(begin, end - begin));
    begin = end + 1;
  }
  if (!segments.empty() && segments.back().empty()) segments.pop_back();
  return segments;
}

Shape ParsePoints(const json& body) {
  if (!body.is_object() || !body.contains("points") || !body["points"].is_array())
    throw HttpError{400, "expected {\"points\": [[x, y], ...], \"version\": \"...\"}"};
  if (!body.contains("version") || !body["version"].is_string())
    throw HttpError{400, "missing \"version\": the version of the annotation the edit started from"};
  const json& pts = body["points"];
  if (pts.empty() || pts.size() > 10000) throw HttpError{400, std::to_string(pts.size()) + " points: expected 1 to 10000"};
  Shape s(2, static_cast<Eigen::Index>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) {
    const json& p = pts[i];
    if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number())
      throw HttpError{400, "point " + std::to_string(i) + " must be [x, y] (two numbers), got " + Dump(p)};
    s(0, static_cast<Eigen::Index>(i)) = p[0].get<double>();
    s(1, static_cast<Eigen::Index>(i)) = p[1].get<double>();
  }
  return s;
}

json Server::StateJson() {
  json j;
  j["folder"] = folder_->path();
  j["writable"] = folder_->writable();
  j["warnings"] = folder_->warnings();
  const LandmarkTemplate t = folder_->landmark_template();
  json tj;
  tj["num_points"] = t.num_points;
  tj["names"] = t.names;
  tj["source"] = t.source;
  tj["paths_known"] = t.paths_known;
  tj["paths"] = json::array();
  for (const auto& p : t.paths) tj["paths"].push_back({{"points", p.points}, {"closed", p.closed}});
  tj["outline"] = t.outline;
  tj["mirror"] = json::array();
  for (const auto& [a, b] : t.mirror) tj["mirror"].push_back({a, b});
  j["template"] = tj;
  {
    std::lock_guard<std::mutex> lock(mesh_mutex_);
    j["triangles"] = json::array();
    if (t.num_points > 0)
      for (const auto& tri : mesh_)
        if (std::max({tri[0], tri[1], tri[2]}) < t.num_points) j["triangles"].push_back({tri[0], tri[1], tri[2]});
  }
  j["model"] = seed_name_.empty() ? json() : json(seed_name_);
  j["seed_used"] = seed_.has_value();
  j["updating"] = updating_.load();
  j["generation"] = generation_.load();
  if (video_) {
    j["video"] = {{"source", options_.input}, {"every", extraction_.every}, {"frames_decoded", extraction_.frames_decoded},
                  {"fps", extraction_.fps}};
  } else {
    j["video"] = nullptr;
  }
  j["images"] = json::array();
  for (const ImageEntry& e : folder_->Images())
    j["images"].push_back({{"name", e.name}, {"width", e.width}, {"height", e.height}, {"annotated", e.annotated},
                           {"version", e.version}, {"error", e.error}});
  return j;
}

void Server::Handle(SoupServerMessage* msg, GHashTable* query) {
  CheckOrigin(msg);
  const std::string method = soup_server_message_get_method(msg);
  const std::vector<std::string> seg = PathSegments(g_uri_get_path(soup_server_message_get_uri(msg)));
  const bool get = method == "GET" || method == "HEAD";

  if (seg.empty() || seg[0] != "api") {
    if (!get) throw HttpError{405, method + " is not allowed on the page's files"};
    const std::string name = seg.empty() ? "index.html" : seg.size() == 1 ? seg[0] : "";
    if (name == "favicon.ico") {  // none: answered, so browsers log no error
      soup_server_message_set_status(msg, 204, nullptr);
      return;
    }
    for (size_t i = 0; i < kNumWebAssets; ++i)
      if (name == kWebAssets[i].name) {
        ReplyBytes(msg, 200, kWebAssets[i].content_type,
                   std::string(reinterpret_cast<const char*>(kWebAssets[i].data), kWebAssets[i].size));
        return;
      }
    throw HttpError{404, "no page file '" + (seg.empty() ? std::string("/") : seg.back()) + "'"};
  }
  const std::string what = seg.size() >= 2 ? seg[1] : "";
  const std::string name = seg.size() == 3 ? seg[2] : "";
  if (seg.size() > 3) throw HttpError{404, "no such API path (image names never contain '/')"};

  if (what == "state" && seg.size() == 2) {
    if (!get) throw HttpError{405, "GET /api/state"};
    folder_->Rescan();
    Reply(msg, 200, StateJson());
    return;
  }
  if (what == "image" && seg.size() == 3) {
    if (!get) throw HttpError{405, "GET /api/image/NAME"};
    const std::string path = folder_->ImagePath(name);  // 404 unless listed
    const std::string ext = fs::path(name).extension().string();
    std::string lower = ext;
    for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    const char* type = lower == ".png" ? "image/png" : lower == ".bmp" ? "image/bmp"
                       : (lower == ".jpg" || lower == ".jpeg") ? "image/jpeg" : "image/x-portable-anymap";
    gchar* data = nullptr;
    gsize size = 0;
    GError* err = nullptr;
    if (!g_file_get_contents(path.c_str(), &data, &size, &err)) {
      std::string why = err ? err->message : "cannot read";
      g_clear_error(&err);
      throw HttpError{500, why};
    }
    ReplyBytes(msg, 200, type, std::string(data, size));
    g_free(data);
    return;
  }
  if (what == "annotation" && seg.size() == 3) {
    if (get) {
      const AnnotationRead r = folder_->Read(name);
      Reply(msg, 200, {{"image", name}, {"points", r.points ? PointsJson(*r.points) : json()}, {"version", r.version},
                       {"error", r.error}});
      return;
    }
    if (method != "PUT") throw HttpError{405, "GET or PUT /api/annotation/NAME"};
    const json body = ParseBody(msg);
    const Shape points = ParsePoints(body);
    const std::string version = folder_->Write(name, points, body["version"].get<std::string>());
    RequestUpdate();
    Reply(msg, 200, {{"image", name}, {"version", version}});
    return;
  }
  if (what == "proposal" && seg.size() == 3) {
    if (!get) throw HttpError{405, "GET /api/proposal/NAME"};
    const std::string path = folder_->ImagePath(name);
    const int generation = generation_.load();
    {
      std::lock_guard<std::mutex> lock(cache_mutex_);
      auto it = proposal_cache_.find(name);
      if (it != proposal_cache_.end() && it->second.first == generation) {
        Reply(msg, 200, it->second.second);
        return;
      }
    }
    const int num_points = folder_->landmark_template().num_points;
    Defer(msg, [this, name, path, generation, num_points] {
      const Proposal p = proposer_->Propose(path);
      json j = {{"image", name}, {"source", ProposalSourceName(p.source)}, {"fit_error", p.fit_error},
                {"generation", generation}};
      j["points"] = p.shape.cols() > 0 && (num_points == 0 || p.shape.cols() == num_points) ? PointsJson(p.shape) : json();
      std::lock_guard<std::mutex> lock(cache_mutex_);
      proposal_cache_[name] = {generation, j};
      return std::make_pair(200, j);
    });
    return;
  }
  if (what == "suggest" && seg.size() == 2) {
    if (!get) throw HttpError{405, "GET /api/suggest?count=K"};
    int count = 1;
    if (query)
      if (const char* c = static_cast<const char*>(g_hash_table_lookup(query, "count"))) {
        try {
          count = tools::ParseInt("count", c, 1, 1000);
        } catch (const std::exception& e) {
          throw HttpError{400, e.what()};
        }
      }
    std::vector<std::string> frames;
    for (const ImageEntry& e : folder_->Images()) frames.push_back(folder_->path() + "/" + e.name);
    Defer(msg, [this, frames, count] {
      json names = json::array();
      for (const std::string& f : proposer_->Suggest(frames, count)) names.push_back(fs::path(f).filename().string());
      return std::make_pair(200, json{{"images", names}});
    });
    return;
  }
  if (what == "frames" && seg.size() == 2) {
    if (method != "POST") throw HttpError{405, "POST /api/frames"};
    if (!video_) throw HttpError{400, "the input is a folder of images, not a video: no frames to extract"};
    const json body = ParseBody(msg);
    if (!body.is_object() || !body.contains("frames") || !body["frames"].is_array() || body["frames"].empty())
      throw HttpError{400, "expected {\"frames\": [N, ...]}"};
    FrameSelection selection;
    for (const json& f : body["frames"]) {
      if (!f.is_number_integer() || f.get<long long>() < 0 || f.get<long long>() > 10'000'000)
        throw HttpError{400, "a frame number is a whole number from 0, got " + Dump(f)};
      selection.picked.insert(static_cast<int>(f.get<long long>()));
    }
    if (selection.picked.size() > 1000) throw HttpError{400, "at most 1000 frames at once"};
    Defer(msg, [this, selection] {
      const ExtractionResult r = ExtractFrames(options_.input, folder_->path(), selection);
      folder_->Rescan();
      json missing = json::array();
      for (int f : selection.picked)
        if (f >= r.frames_decoded) missing.push_back(f);
      json j = {{"added", r.written}, {"frames_decoded", r.frames_decoded}};
      if (!missing.empty()) {
        j["missing"] = missing;
        j["error"] = "the video has " + std::to_string(r.frames_decoded) + " frames: " + Dump(missing) + " not found";
      }
      return std::make_pair(200, j);
    });
    return;
  }
  throw HttpError{404, "no such API path: /" + [&] {
    std::string p;
    for (size_t i = 0; i < seg.size(); ++i) p += (i ? "/" : "") + seg[i];
    return p;
  }()};
}

int Server::Run() {
  context_ = g_main_context_default();
  loop_ = g_main_loop_new(context_, FALSE);
  soup_ = soup_server_new("server-header", "aam-annotate ", nullptr);
  soup_server_add_early_handler(soup_, nullptr, &Server::OnEarly, this, nullptr);
  soup_server_add_handler(soup_, nullptr, &Server::OnRequest, this, nullptr);
  GError* err = nullptr;
  std::string why;
  const bool fixed = options_.port >= 0;
  const int first = fixed ? options_.port : kDefaultPort;
  bool listening = false;
  for (int k = 0; k < (fixed ? 1 : kPortsTried) && !listening; ++k) {
    // 127.0.0.1 only: soup_server_listen_local binds the loopback address.
    listening = soup_server_listen_local(soup_, static_cast<guint>(first + k), SOUP_SERVER_LISTEN_IPV4_ONLY, &err);
    if (!listening) {
      why = err ? err->message : "unknown error";
      g_clear_error(&err);
    }
  }
  if (!listening)
    throw Error(fixed ? "cannot listen on 127.0.0.1:" + std::to_string(first) + ": " + why
                      : "no free port in " + std::to_string(first) + "-" + std::to_string(first + kPortsTried - 1) +
                            " (" + why + "); give --port N or --port 0");
  GSList* uris = soup_server_get_uris(soup_);
  if (uris) port_ = g_uri_get_port(static_cast<GUri*>(uris->data));
  g_slist_free_full(uris, reinterpret_cast<GDestroyNotify>(g_uri_unref));

  worker_ = std::thread([this] { WorkerLoop(); });
  updater_ = std::thread([this] { UpdaterLoop(); });
  RequestUpdate();  // the interim model from what is annotated already

  const std::vector<ImageEntry> images = folder_->Images();
  const size_t annotated = std::count_if(images.begin(), images.end(), [](const ImageEntry& e) { return e.annotated; });
  const LandmarkTemplate t = folder_->landmark_template();
  for (const std::string& w : folder_->warnings()) std::fprintf(stderr, "aam-annotate: warning: %s\n", w.c_str());
  for (const ImageEntry& e : images)
    if (!e.error.empty()) std::fprintf(stderr, "aam-annotate: warning: %s: %s (it will not be overwritten)\n",
                                       e.name.c_str(), e.error.c_str());
  std::fprintf(stderr, "aam-annotate: %s: %zu images, %zu annotated; template: %d points from %s%s\n",
               folder_->path().c_str(), images.size(), annotated, t.num_points, t.source.c_str(),
               seed_ ? (", proposals with the seed model " + seed_name_).c_str() : "");
  std::printf("aam-annotate: open http://127.0.0.1:%d/ in a browser (Ctrl-C stops)\n", port_);
  std::fflush(stdout);

  auto quit = +[](gpointer loop) -> gboolean {
    g_main_loop_quit(static_cast<GMainLoop*>(loop));
    return G_SOURCE_CONTINUE;
  };
  const guint sigint = g_unix_signal_add(SIGINT, quit, loop_);
  const guint sigterm = g_unix_signal_add(SIGTERM, quit, loop_);
  g_main_loop_run(loop_);
  g_source_remove(sigint);
  g_source_remove(sigterm);
  soup_server_disconnect(soup_);
  std::fprintf(stderr, "aam-annotate: stopped; every saved annotation is on disk\n");
  return 0;
}

}  // namespace

int Serve(const ServerOptions& options) {
  Server server(options);
  return server.Run();
}

}  // namespace aam::annotate
