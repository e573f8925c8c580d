#include "core/box2d_bridge.hpp"

#include <box2d/box2d.h>

#include <limits>

namespace batchnav {

struct Box2DScene::Impl {
  std::vector<std::unique_ptr<b2Shape>> shapes;
  b2World world{b2Vec2(0.0f, 0.0f)};
  b2DynamicTree tree;
};

namespace {

struct ClosestHit final : b2RayCastCallback {
  float fraction = -1.0f;
  float ReportFixture(b2Fixture*, const b2Vec2&, const b2Vec2&, float f) override {
    fraction = f;
    return f;  // clip the ray: only nearer hits are reported from now on
  }
};

struct TreeCollector {
  const b2DynamicTree* tree;
  std::vector<int>* out;
  bool QueryCallback(int32 proxy) {
    out->push_back(int(reinterpret_cast<intptr_t>(tree->GetUserData(proxy))));
    return true;
  }
};

}  // namespace

Box2DScene::Box2DScene(const Map& map) : impl_(std::make_unique<Impl>()) {
  auto& shapes = impl_->shapes;
  for (const Segment& s : map.segments()) {
    auto e = std::make_unique<b2EdgeShape>();
    e->SetTwoSided(b2Vec2(s.x0, s.y0), b2Vec2(s.x1, s.y1));
    e->m_radius = 0.0f;
    shapes.push_back(std::move(e));
  }
  for (const Box& b : map.boxes()) {
    auto p = std::make_unique<b2PolygonShape>();
    p->SetAsBox(b.hx, b.hy, b2Vec2(b.cx, b.cy), b.angle);
    p->m_radius = 0.0f;  // exact solid, no collision skin
    shapes.push_back(std::move(p));
  }
  for (const Circle& c : map.circles()) {
    auto p = std::make_unique<b2CircleShape>();
    p->m_p.Set(c.cx, c.cy);
    p->m_radius = c.r;
    shapes.push_back(std::move(p));
  }
  b2BodyDef def;  // static body at the origin
  b2Body* body = impl_->world.CreateBody(&def);
  b2Transform identity;
  identity.SetIdentity();
  for (size_t i = 0; i < shapes.size(); ++i) {
    body->CreateFixture(shapes[i].get(), 0.0f);
    b2AABB box;
    shapes[i]->ComputeAABB(&box, identity, 0);
    impl_->tree.CreateProxy(box, reinterpret_cast<void*>(intptr_t(i)));
  }
}

Box2DScene::~Box2DScene() = default;

float Box2DScene::ray_cast_shapes(float ox, float oy, float dx, float dy, float max_range) const {
  b2RayCastInput in;
  in.p1.Set(ox, oy);
  in.p2.Set(ox + dx * max_range, oy + dy * max_range);
  in.maxFraction = 1.0f;
  b2Transform identity;
  identity.SetIdentity();
  float best = std::numeric_limits<float>::infinity();
  for (const auto& s : impl_->shapes) {
    b2RayCastOutput out;
    if (s->RayCast(&out, in, identity, 0)) best = std::min(best, out.fraction * max_range);
  }
  return best;
}

float Box2DScene::ray_cast_world(float ox, float oy, float dx, float dy, float max_range) const {
  ClosestHit cb;
  impl_->world.RayCast(&cb, b2Vec2(ox, oy), b2Vec2(ox + dx * max_range, oy + dy * max_range));
  return cb.fraction < 0.0f ? std::numeric_limits<float>::infinity() : cb.fraction * max_range;
}

bool Box2DScene::circle_overlaps(float cx, float cy, float r) const {
  b2CircleShape robot;
  robot.m_p.Set(0.0f, 0.0f);
  robot.m_radius = r;
  b2Transform at, identity;
  at.Set(b2Vec2(cx, cy), 0.0f);
  identity.SetIdentity();
  for (const auto& s : impl_->shapes)
    if (b2TestOverlap(s.get(), 0, &robot, 0, identity, at)) return true;
  return false;
}

bool Box2DScene::box_overlaps(float cx, float cy, float hx, float hy) const {
  b2PolygonShape cell;
  cell.SetAsBox(hx, hy);
  cell.m_radius = 0.0f;
  b2Transform at, identity;
  at.Set(b2Vec2(cx, cy), 0.0f);
  identity.SetIdentity();
  thread_local std::vector<int> near;
  near.clear();
  query({cx - hx, cy - hy, cx + hx, cy + hy}, near);
  for (int i : near)
    if (b2TestOverlap(impl_->shapes[size_t(i)].get(), 0, &cell, 0, identity, at)) return true;
  return false;
}

bool Box2DScene::circle_overlaps_circle(float ax, float ay, float ar, float bx, float by,
                                        float br) {
  b2CircleShape a, b;
  a.m_radius = ar;
  b.m_radius = br;
  b2Transform ta, tb;
  ta.Set(b2Vec2(ax, ay), 0.0f);
  tb.Set(b2Vec2(bx, by), 0.0f);
  return b2TestOverlap(&a, 0, &b, 0, ta, tb);
}

namespace {

b2AABB to_b2(const Aabb& box) {
  b2AABB b;
  b.lowerBound.Set(box.min_x, box.min_y);
  b.upperBound.Set(box.max_x, box.max_y);
  return b;
}

// The proxies' tags (user data) overlapping `box`, into out (cleared first).
void query_tree(const b2DynamicTree& tree, const Aabb& box, std::vector<int>& out) {
  out.clear();
  TreeCollector c{&tree, &out};
  tree.Query(&c, to_b2(box));
}

}  // namespace

void Box2DScene::query(const Aabb& box, std::vector<int>& out) const {
  query_tree(impl_->tree, box, out);
}

struct Box2DTree::Impl {
  b2DynamicTree tree;
};

Box2DTree::Box2DTree(const std::vector<Aabb>& boxes, const std::vector<int>& tags)
    : impl_(std::make_unique<Impl>()) {
  for (size_t i = 0; i < boxes.size(); ++i)
    impl_->tree.CreateProxy(to_b2(boxes[i]), reinterpret_cast<void*>(intptr_t(tags[i])));
  impl_->tree.RebuildBottomUp();  // a static tree: build it once, balanced
}

Box2DTree::~Box2DTree() = default;

void Box2DTree::query(const Aabb& box, std::vector<int>& out) const {
  query_tree(impl_->tree, box, out);
}

}  // namespace batchnav
