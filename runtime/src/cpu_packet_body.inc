// runtime/src/cpu_packet_body.inc (internal): the packet tracer's body, included by
// cpu_trace.cpp once per lane width (SVO_PACKET_V: the lane operations, SVO_PACKET_FN its name,
// SVO_PACKET_ATTR its attributes: the AVX version needs its own target), so that the one body
// is compiled for each instruction set. Not a header: no include guard, no declarations of its
// own besides the function.
template <bool Hw, bool Node, bool Slab>
SVO_PACKET_ATTR unsigned SVO_PACKET_FN(const Context& cx, const glm::vec3* o, const glm::vec3* d, unsigned lanes,
                                       float tMin, float tMax, float cullLo, float cullHi, Hit* hits,
                                       std::uint64_t* visited) {
  constexpr bool kCoords = Node || Slab;  // cell coordinates tracked (cpu_trace.cpp traceImpl)
  using V = SVO_PACKET_V;
  using R = typename V::R;
  constexpr unsigned N = V::N;
  struct PacketEntry {
    R n0[3], n1[3];
    std::uint64_t index;
    std::uint32_t level;
    unsigned mask, k, act;
    std::uint32_t x, y, z;  // node granularity (cpu_trace.cpp traceImpl)
    DrawState draw;
  };
  const format::View& view = cx.object->view();
  if (cx.lod.drawn_level == 0) return kPacketFallback;
  RaySetup rs[N];
  unsigned mirror = 8, act = 0;
  alignas(32) float t0[3][N], t1[3][N], ts[N], tn[N];
  for (unsigned l = 0; l < N; ++l) {
    if (!((lanes >> l) & 1u)) {
      for (int a = 0; a < 3; ++a) t0[a][l] = t1[a][l] = 0.0f;
      ts[l] = tn[l] = 0.0f;
      continue;
    }
    setupRay(cx, o[l], d[l], tMin, tMax, cullLo, cullHi, &rs[l]);
    if (mirror == 8) mirror = rs[l].mirror;
    else if (mirror != rs[l].mirror) return kPacketFallback;
    for (int a = 0; a < 3; ++a) {
      t0[a][l] = rs[l].t0[a];
      t1[a][l] = rs[l].t1[a];
    }
    ts[l] = rs[l].tStart;
    tn[l] = rs[l].tEnd;
    ++*visited;
    if (!(rs[l].tStart < rs[l].tEnd)) continue;
    const float te = vmax(vmax(rs[l].t0[0], rs[l].t0[1]), rs[l].t0[2]);
    const float tx = vmin(vmin(rs[l].t1[0], rs[l].t1[1]), rs[l].t1[2]);
    if (te < tx && tx > rs[l].tStart && te < rs[l].tEnd) act |= 1u << l;
  }
  if (act == 0) return 0;
  const std::uint32_t last = cx.lod.drawn_level - 1;
  DrawState objectDraw;
  objectDraw.drawn = true;
  objectDraw.transition = cx.lod.transition;
  objectDraw.weight = cx.lod.weight;
  objectDraw.scale = cx.scale;
  std::uint32_t nx = 0, ny = 0, nz = 0;
  DrawState nDraw;
  if constexpr (Node) nDraw = nodeDrawState(*cx.node, 0, 0, 0, 0);
  const R half = V::set1(0.5f);
  const R tStart = V::load(ts), tEnd = V::load(tn);
  // The node's mirrored entry, middle and exit planes per axis, one variable each so that they
  // stay in registers (indexed arrays were kept on the stack, a store and a load per child).
  R n0x = V::load(t0[0]), n0y = V::load(t0[1]), n0z = V::load(t0[2]);
  R n1x = V::load(t1[0]), n1y = V::load(t1[1]), n1z = V::load(t1[2]);
  R nmx = V::mul(half, V::add(n0x, n1x)), nmy = V::mul(half, V::add(n0y, n1y)), nmz = V::mul(half, V::add(n0z, n1z));
  PacketEntry stack[format::kMaxLevels];
  int depth = 0;
  ParentAttr parent;  // the drawn children's parent, decoded on first use (cpu_trace.cpp)
  std::uint64_t nIndex = 0;
  std::uint32_t level = 0;
  unsigned nMask = view.level(0).mask(0), k = 0, nAct = act, done = 0;
  std::uint64_t tested = 0;
  // Start node (cpu_trace.cpp traceImpl): taken when every lane may start there; the lanes that
  // find no hit in it and leave it inside their range (`again`, at txs) are walked again
  // together from the root, their cells tested past its exit (tCell below).
  unsigned again = 0;
  alignas(32) float txs[N];
  if (const StartNode* sn = cx.start; sn != nullptr) {
    R a0x = n0x, a0y = n0y, a0z = n0z, a1x = n1x, a1y = n1y, a1z = n1z, amx = nmx, amy = nmy, amz = nmz;
    for (std::uint32_t j = 0; j < sn->level; ++j) {
      const std::uint32_t sh = sn->level - 1 - j;
      const unsigned m = (((sn->x >> sh) & 1u) | (((sn->y >> sh) & 1u) << 1) | (((sn->z >> sh) & 1u) << 2)) ^ mirror;
      const bool ux = m & 1u, uy = m & 2u, uz = m & 4u;
      const R c0x = ux ? amx : a0x, c0y = uy ? amy : a0y, c0z = uz ? amz : a0z;
      const R c1x = ux ? a1x : amx, c1y = uy ? a1y : amy, c1z = uz ? a1z : amz;
      a0x = c0x;
      a0y = c0y;
      a0z = c0z;
      a1x = c1x;
      a1y = c1y;
      a1z = c1z;
      amx = V::mul(half, V::add(a0x, a1x));
      amy = V::mul(half, V::add(a0y, a1y));
      amz = V::mul(half, V::add(a0z, a1z));
    }
    alignas(32) float tes[N];
    V::store(tes, V::max(a0z, V::max(a0y, a0x)));
    V::store(txs, V::min(a1z, V::min(a1y, a1x)));
    unsigned ok = 0, leaves = 0;
    for (unsigned l = 0; l < N; ++l) {
      if (!((act >> l) & 1u)) continue;
      const float te = tes[l], tx = txs[l];
      if (te <= ts[l] && te < tx && tx > ts[l] && te < tn[l]) ok |= 1u << l;
      if (tx < tn[l]) leaves |= 1u << l;
    }
    if (ok == act) {
      level = sn->level;
      nIndex = sn->index;
      if constexpr (kCoords) {
        nx = sn->x;
        ny = sn->y;
        nz = sn->z;
      }
      if constexpr (Node) nDraw = sn->draw;
      nMask = view.level(level).mask(nIndex);
      n0x = a0x;
      n0y = a0y;
      n0z = a0z;
      n1x = a1x;
      n1y = a1y;
      n1z = a1z;
      nmx = amx;
      nmy = amy;
      nmz = amz;
      again = leaves;
    }
  }
  R tCell = tStart;  // cells are tested against [tCell, tEnd) (cpu_trace.cpp traceImpl)
  for (;;) {
    const unsigned live = nAct & ~done;
    if (k == 8 || live == 0) {
      if (depth == 0) {
        // The lanes that left the start node without a hit: again from the root, cells past its
        // exit (cpu_trace.cpp traceImpl).
        const unsigned rest = again & act & ~done;
        if (rest == 0) break;
        again = 0;
        act = rest;
        nAct = rest;
        tCell = V::max(V::load(txs), tStart);
        level = 0;
        nIndex = 0;
        nMask = view.level(0).mask(0);
        k = 0;
        if constexpr (kCoords) nx = ny = nz = 0;
        if constexpr (Node) nDraw = nodeDrawState(*cx.node, 0, 0, 0, 0);
        n0x = V::load(t0[0]);
        n0y = V::load(t0[1]);
        n0z = V::load(t0[2]);
        n1x = V::load(t1[0]);
        n1y = V::load(t1[1]);
        n1z = V::load(t1[2]);
        nmx = V::mul(half, V::add(n0x, n1x));
        nmy = V::mul(half, V::add(n0y, n1y));
        nmz = V::mul(half, V::add(n0z, n1z));
        continue;
      }
      const PacketEntry& e = stack[--depth];
      n0x = e.n0[0];
      n0y = e.n0[1];
      n0z = e.n0[2];
      n1x = e.n1[0];
      n1y = e.n1[1];
      n1z = e.n1[2];
      nmx = V::mul(half, V::add(n0x, n1x));
      nmy = V::mul(half, V::add(n0y, n1y));
      nmz = V::mul(half, V::add(n0z, n1z));
      nIndex = e.index;
      level = e.level;
      nMask = e.mask;
      k = e.k;
      nAct = e.act;
      if constexpr (kCoords) {
        nx = e.x;
        ny = e.y;
        nz = e.z;
      }
      if constexpr (Node) nDraw = e.draw;
      continue;
    }
    const unsigned m = k++;
    const unsigned slot = m ^ mirror;
    const bool real = (nMask >> slot) & 1u;
    const DrawState& ds = Node ? nDraw : objectDraw;
    const bool drawnHere = Node ? nDraw.drawn : level == last;
    if (!real && !(drawnHere && ds.transition)) continue;
    const bool ux = m & 1u, uy = m & 2u, uz = m & 4u;
    const R c0x = ux ? nmx : n0x, c0y = uy ? nmy : n0y, c0z = uz ? nmz : n0z;
    const R c1x = ux ? n1x : nmx, c1y = uy ? n1y : nmy, c1z = uz ? n1z : nmz;
    const R te = V::max(c0z, V::max(c0y, c0x));
    const R tx = V::min(c1z, V::min(c1y, c1x));
    tested += static_cast<unsigned>(__builtin_popcount(live));
    const unsigned pass = V::mask(V::land(V::land(V::lt(te, tx), V::gt(tx, tCell)), V::lt(te, tEnd))) & live;
    if (pass == 0) continue;
    const format::LevelView& lv = view.level(level);
    if (drawnHere) {
      alignas(32) float tev[N], txv[N], c0v[3][N], c1v[3][N];
      V::store(tev, te);
      if constexpr (Slab) V::store(txv, tx);
      V::store(c0v[0], c0x);
      V::store(c0v[1], c0y);
      V::store(c0v[2], c0z);
      V::store(c1v[0], c1x);
      V::store(c1v[1], c1y);
      V::store(c1v[2], c1z);
      // The box's own part once for the lanes that reach it, the ray's part per lane
      // (cpu_trace.cpp, realBox / realHit).
      if (real) {
        RealBox b;
        realBox<Hw, Slab>(cx, ds, lv, level, nIndex, slot, nx, ny, nz, &parent, &b);
        for (unsigned l = 0; l < N; ++l) {
          if (!((pass >> l) & 1u)) continue;
          const glm::vec3 og = Slab ? o[l] - cx.gridMin : glm::vec3(0.0f);
          if (realHit<Slab>(cx, ds, lv, level, nIndex, nx, ny, nz, &parent, &b, tev[l], Slab ? txv[l] : 0.0f, ts[l],
                            tn[l], tMin, og, d[l], &hits[l]))
            done |= 1u << l;
        }
      } else {
        RedundantBox b;
        redundantBox<Hw, Slab>(cx, ds, lv, level, nIndex, slot, mirror, nx, ny, nz, &parent, &b);
        for (unsigned l = 0; l < N && !b.empty; ++l) {
          if (!((pass >> l) & 1u)) continue;
          const glm::vec3 og = Slab ? o[l] - cx.gridMin : glm::vec3(0.0f);
          const float a0[3] = {c0v[0][l], c0v[1][l], c0v[2][l]}, a1[3] = {c1v[0][l], c1v[1][l], c1v[2][l]};
          if (redundantHit<Slab>(cx, lv, level, nIndex, slot, nx, ny, nz, &parent, &b, a0, a1, ts[l], tn[l], tMin, og,
                                 d[l], &hits[l]))
            done |= 1u << l;
        }
      }
      if ((act & ~done) == 0) break;
      continue;
    }
    // Descend into the child with the lanes that pierce it; the node resumes after it.
    PacketEntry& e = stack[depth++];
    e.n0[0] = n0x;
    e.n0[1] = n0y;
    e.n0[2] = n0z;
    e.n1[0] = n1x;
    e.n1[1] = n1y;
    e.n1[2] = n1z;
    e.index = nIndex;
    e.level = level;
    e.mask = nMask;
    e.k = k;
    e.act = nAct;
    if constexpr (kCoords) {
      e.x = nx;
      e.y = ny;
      e.z = nz;
    }
    if constexpr (Node) e.draw = nDraw;
    nIndex = childIndexOf<Hw>(lv, nIndex, slot);
    ++level;
    nMask = view.level(level).mask(nIndex);
    if constexpr (kCoords) {
      nx = 2 * nx + (slot & 1u);
      ny = 2 * ny + ((slot >> 1) & 1u);
      nz = 2 * nz + ((slot >> 2) & 1u);
    }
    if constexpr (Node) nDraw = nodeDrawState(*cx.node, level, nx, ny, nz);
    n0x = c0x;
    n0y = c0y;
    n0z = c0z;
    n1x = c1x;
    n1y = c1y;
    n1z = c1z;
    nmx = V::mul(half, V::add(n0x, n1x));
    nmy = V::mul(half, V::add(n0y, n1y));
    nmz = V::mul(half, V::add(n0z, n1z));
    k = 0;
    nAct = pass;
  }
  *visited += tested;
  return done;
}
