// occt_model.cpp: the OpenCASCADE side of occt_model.h (read, sew, number,
// evaluate, project). Every entry point catches OCCT's exceptions and turns
// them into an error message; nothing escapes into the C side.
#include "occt_model.h"

#include <BRepAdaptor_Surface.hxx>
#include <BRepBuilderAPI_Sewing.hxx>
#include <BRepGProp.hxx>
#include <BRepTools.hxx>
#include <BRepTools_WireExplorer.hxx>
#include <BRep_Builder.hxx>
#include <BRep_Tool.hxx>
#include <GProp_GProps.hxx>
#include <Geom2d_Curve.hxx>
#include <GeomAPI_ProjectPointOnSurf.hxx>
#include <Geom_BSplineSurface.hxx>
#include <Geom_BezierSurface.hxx>
#include <Geom_ConicalSurface.hxx>
#include <Geom_Curve.hxx>
#include <Geom_CylindricalSurface.hxx>
#include <Geom_OffsetSurface.hxx>
#include <Geom_Plane.hxx>
#include <Geom_RectangularTrimmedSurface.hxx>
#include <Geom_SphericalSurface.hxx>
#include <Geom_Surface.hxx>
#include <Geom_SurfaceOfLinearExtrusion.hxx>
#include <Geom_SurfaceOfRevolution.hxx>
#include <Geom_ToroidalSurface.hxx>
#include <IFSelect_ReturnStatus.hxx>
#include <IGESControl_Reader.hxx>
#include <Message.hxx>
#include <Message_Messenger.hxx>
#include <Message_PrinterOStream.hxx>
#include <STEPControl_Reader.hxx>
#include <Standard_Failure.hxx>
#include <TopExp.hxx>
#include <TopExp_Explorer.hxx>
#include <TopTools_IndexedDataMapOfShapeListOfShape.hxx>
#include <TopTools_IndexedMapOfShape.hxx>
#include <TopTools_ListOfShape.hxx>
#include <TopoDS.hxx>
#include <TopoDS_Edge.hxx>
#include <TopoDS_Face.hxx>
#include <TopoDS_Shape.hxx>
#include <TopoDS_Vertex.hxx>
#include <TopoDS_Wire.hxx>
#include <gp_Pnt.hxx>
#include <gp_Pnt2d.hxx>
#include <gp_Vec.hxx>
#include <gp_Vec2d.hxx>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <string>
#include <sys/stat.h>
#include <vector>

namespace {

struct Face {
    TopoDS_Face f;             // as in the shape (its orientation decides `reversed`)
    TopoDS_Face ff;            // the same face oriented FORWARD: its own (u, v)
    Handle(Geom_Surface) s;    // with the face's location applied
    int reversed = 0;
    double dom[4] = {0, 0, 0, 0}; // served
    std::vector<TopoDS_Edge> wire; // outer wire, oriented as the forward face runs it
    int nwires = 0;
};

} // namespace

struct occt_model {
    std::string path, format;
    TopoDS_Shape shape;
    TopTools_IndexedMapOfShape faces, edges, vertices;
    TopTools_IndexedDataMapOfShapeListOfShape edge_faces;
    std::vector<Face> face;   // index id-1
    occt_sew_info_t sew = {};
};

static int fail(char *err, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    if (err)
        vsnprintf(err, OCCT_MSG, fmt, ap);
    va_end(ap);
    return -1;
}

static std::string what_of(const Standard_Failure &e)
{
    const char *m = e.GetMessageString();
    std::string s = e.DynamicType()->Name();
    if (m && *m)
        s += std::string(": ") + m;
    return s;
}

// OCCT prints its readers' chatter on stdout; the engine's stdout is its own.
static void quiet_occt()
{
    static bool done = false;
    if (done)
        return;
    done = true;
    const Handle(Message_Messenger) &msg = Message::DefaultMessenger();
    msg->RemovePrinters(STANDARD_TYPE(Message_PrinterOStream));
}

static std::string lower_ext(const std::string &p)
{
    size_t dot = p.find_last_of('.');
    size_t slash = p.find_last_of('/');
    if (dot == std::string::npos || (slash != std::string::npos && dot < slash))
        return "";
    std::string e = p.substr(dot + 1);
    for (char &c : e)
        c = (char)std::tolower((unsigned char)c);
    return e;
}

static int count_free(const TopoDS_Shape &s, int *shared, int *multiple)
{
    TopTools_IndexedDataMapOfShapeListOfShape m;
    TopExp::MapShapesAndAncestors(s, TopAbs_EDGE, TopAbs_FACE, m);
    int nfree = 0, nsh = 0, nmul = 0;
    for (int k = 1; k <= m.Extent(); k++) {
        const TopoDS_Edge &e = TopoDS::Edge(m.FindKey(k));
        if (BRep_Tool::Degenerated(e))
            continue;
        // a seam lists its face twice
        TopTools_IndexedMapOfShape fs;
        for (TopTools_ListOfShape::Iterator it(m(k)); it.More(); it.Next())
            fs.Add(it.Value());
        if (fs.Extent() == 1 && !BRep_Tool::IsClosed(e, TopoDS::Face(fs(1))))
            nfree++;
        else if (fs.Extent() == 2)
            nsh++;
        else if (fs.Extent() > 2)
            nmul++;
    }
    if (shared)
        *shared = nsh;
    if (multiple)
        *multiple = nmul;
    return nfree;
}

static const char *type_of(const Handle(Geom_Surface) &s0)
{
    Handle(Geom_Surface) s = s0;
    while (s->IsKind(STANDARD_TYPE(Geom_RectangularTrimmedSurface)))
        s = Handle(Geom_RectangularTrimmedSurface)::DownCast(s)->BasisSurface();
    if (s->IsKind(STANDARD_TYPE(Geom_BSplineSurface)))
        return "bspline";
    if (s->IsKind(STANDARD_TYPE(Geom_BezierSurface)))
        return "bezier";
    if (s->IsKind(STANDARD_TYPE(Geom_Plane)))
        return "plane";
    if (s->IsKind(STANDARD_TYPE(Geom_CylindricalSurface)))
        return "cylinder";
    if (s->IsKind(STANDARD_TYPE(Geom_ConicalSurface)))
        return "cone";
    if (s->IsKind(STANDARD_TYPE(Geom_SphericalSurface)))
        return "sphere";
    if (s->IsKind(STANDARD_TYPE(Geom_ToroidalSurface)))
        return "torus";
    if (s->IsKind(STANDARD_TYPE(Geom_SurfaceOfRevolution)))
        return "revolution";
    if (s->IsKind(STANDARD_TYPE(Geom_SurfaceOfLinearExtrusion)))
        return "extrusion";
    if (s->IsKind(STANDARD_TYPE(Geom_OffsetSurface)))
        return "offset";
    return "other";
}

static int read_shape(const std::string &path, const std::string &ext, TopoDS_Shape &shape,
                      char *err)
{
    const char *p = path.c_str();
    if (ext == "brep") {
        BRep_Builder b;
        if (!BRepTools::Read(shape, p, b) || shape.IsNull())
            return fail(err, "%s: not a readable BREP file (corrupt or truncated)", p);
        return 0;
    }
    if (ext == "step" || ext == "stp") {
        STEPControl_Reader r;
        IFSelect_ReturnStatus st = r.ReadFile(p);
        if (st != IFSelect_RetDone)
            return fail(err, "%s: not a readable STEP file (corrupt or truncated; reader status %d)",
                        p, (int)st);
        if (r.TransferRoots() <= 0)
            return fail(err, "%s: the STEP file has no shape that could be translated", p);
        shape = r.OneShape();
        return 0;
    }
    if (ext == "iges" || ext == "igs") {
        IGESControl_Reader r;
        IFSelect_ReturnStatus st = r.ReadFile(p);
        if (st != IFSelect_RetDone)
            return fail(err, "%s: not a readable IGES file (corrupt or truncated; reader status %d)",
                        p, (int)st);
        if (r.TransferRoots() <= 0)
            return fail(err, "%s: the IGES file has no shape that could be translated", p);
        shape = r.OneShape();
        return 0;
    }
    return fail(err, "%s: unknown CAD format '.%s' (expected .step, .stp, .iges, .igs or .brep)", p,
                ext.c_str());
}

static int build(occt_model *m, char *err)
{
    TopExp::MapShapes(m->shape, TopAbs_FACE, m->faces);
    TopExp::MapShapes(m->shape, TopAbs_EDGE, m->edges);
    TopExp::MapShapes(m->shape, TopAbs_VERTEX, m->vertices);
    TopExp::MapShapesAndAncestors(m->shape, TopAbs_EDGE, TopAbs_FACE, m->edge_faces);
    if (m->faces.Extent() == 0)
        return fail(err, "%s: the model has no face", m->path.c_str());
    m->face.resize((size_t)m->faces.Extent());
    for (int k = 1; k <= m->faces.Extent(); k++) {
        Face &F = m->face[(size_t)k - 1];
        F.f = TopoDS::Face(m->faces(k));
        F.ff = TopoDS::Face(F.f.Oriented(TopAbs_FORWARD));
        F.reversed = F.f.Orientation() == TopAbs_REVERSED;
        F.s = BRep_Tool::Surface(F.ff);
        if (F.s.IsNull())
            return fail(err, "%s: face F%d has no surface", m->path.c_str(), k);
        double u0, u1, v0, v1;
        BRepTools::UVBounds(F.ff, u0, u1, v0, v1);
        if (F.reversed) {
            F.dom[0] = -u1;
            F.dom[1] = -u0;
        } else {
            F.dom[0] = u0;
            F.dom[1] = u1;
        }
        F.dom[2] = v0;
        F.dom[3] = v1;
        for (TopExp_Explorer x(F.ff, TopAbs_WIRE); x.More(); x.Next())
            F.nwires++;
        TopoDS_Wire w = BRepTools::OuterWire(F.ff);
        if (!w.IsNull())
            for (BRepTools_WireExplorer we(w, F.ff); we.More(); we.Next())
                F.wire.push_back(we.Current());
    }
    return 0;
}

extern "C" occt_model_t *occt_model_open(const char *path, double sew_tol, char err[OCCT_MSG])
{
    quiet_occt();
    if (!path)
        return fail(err, "no model path"), nullptr;
    struct stat st;
    if (stat(path, &st) != 0)
        return fail(err, "%s: %s", path, std::strerror(errno)), nullptr;
    if (!S_ISREG(st.st_mode))
        return fail(err, "%s: not a regular file", path), nullptr;
    if (st.st_size == 0)
        return fail(err, "%s: empty file", path), nullptr;
    if (!(sew_tol >= 0 && std::isfinite(sew_tol)))
        return fail(err, "%s: sewing tolerance must be >= 0, got %g", path, sew_tol), nullptr;
    occt_model *m = new (std::nothrow) occt_model;
    if (!m)
        return fail(err, "%s: out of memory", path), nullptr;
    m->path = path;
    std::string ext = lower_ext(path);
    m->format = ext == "stp" ? "step" : ext == "igs" ? "iges" : ext;
    try {
        if (read_shape(m->path, ext, m->shape, err) != 0) {
            delete m;
            return nullptr;
        }
        if (m->shape.IsNull()) {
            fail(err, "%s: the file holds no shape", path);
            delete m;
            return nullptr;
        }
        if (sew_tol > 0) {
            m->sew.sewn = 1;
            m->sew.tolerance = sew_tol;
            m->sew.free_before = count_free(m->shape, nullptr, nullptr);
            BRepBuilderAPI_Sewing sew(sew_tol);
            sew.Add(m->shape);
            sew.Perform();
            TopoDS_Shape r = sew.SewedShape();
            if (r.IsNull()) {
                fail(err, "%s: sewing with tolerance %g gave no shape", path, sew_tol);
                delete m;
                return nullptr;
            }
            m->shape = r;
            m->sew.degenerated = sew.NbDegeneratedShapes();
        }
        m->sew.free_after = count_free(m->shape, &m->sew.shared_after, &m->sew.multiple);
        if (build(m, err) != 0) {
            delete m;
            return nullptr;
        }
    } catch (const Standard_Failure &e) {
        fail(err, "%s: OpenCASCADE failed reading it (corrupt or truncated?): %s", path,
             what_of(e).c_str());
        delete m;
        return nullptr;
    } catch (...) {
        fail(err, "%s: OpenCASCADE failed reading it (corrupt or truncated?)", path);
        delete m;
        return nullptr;
    }
    return m;
}

extern "C" void occt_model_destroy(occt_model_t **mp)
{
    if (!mp || !*mp)
        return;
    try {
        delete *mp;
    } catch (...) {
    }
    *mp = nullptr;
}

extern "C" const char *occt_model_format(const occt_model_t *m) { return m->format.c_str(); }
extern "C" const char *occt_model_path(const occt_model_t *m) { return m->path.c_str(); }
extern "C" void occt_model_sew_info(const occt_model_t *m, occt_sew_info_t *out) { *out = m->sew; }
extern "C" int occt_model_nfaces(const occt_model_t *m) { return m->faces.Extent(); }
extern "C" int occt_model_nedges(const occt_model_t *m) { return m->edges.Extent(); }
extern "C" int occt_model_nvertices(const occt_model_t *m) { return m->vertices.Extent(); }

static const Face *face_of(const occt_model_t *m, int face, char *err)
{
    if (face < 1 || face > (int)m->face.size()) {
        fail(err, "%s: no face F%d (the model has F1..F%d)", m->path.c_str(), face,
             (int)m->face.size());
        return nullptr;
    }
    return &m->face[(size_t)face - 1];
}

static int vertex_id(const occt_model_t *m, const TopoDS_Vertex &v)
{
    return v.IsNull() ? 0 : m->vertices.FindIndex(v);
}

extern "C" int occt_face_info(const occt_model_t *m, int face, occt_face_info_t *out,
                              char err[OCCT_MSG])
{
    const Face *F = face_of(m, face, err);
    if (!F)
        return -1;
    try {
        std::memset(out, 0, sizeof *out);
        std::snprintf(out->type, sizeof out->type, "%s", type_of(F->s));
        std::memcpy(out->dom, F->dom, sizeof out->dom);
        out->reversed = F->reversed;
        out->uperiodic = F->s->IsUPeriodic();
        out->vperiodic = F->s->IsVPeriodic();
        out->nwires = F->nwires;
        out->nedges = (int)F->wire.size();
        GProp_GProps g;
        BRepGProp::SurfaceProperties(F->ff, g);
        out->area = g.Mass();
    } catch (const Standard_Failure &e) {
        return fail(err, "%s: face F%d: %s", m->path.c_str(), face, what_of(e).c_str());
    }
    return 0;
}

extern "C" int occt_face_wire(const occt_model_t *m, int face, size_t cap, occt_wire_edge_t *out,
                              size_t *n, char err[OCCT_MSG])
{
    const Face *F = face_of(m, face, err);
    if (!F)
        return -1;
    *n = 0;
    try {
        for (const TopoDS_Edge &e : F->wire) {
            if (*n >= cap)
                return fail(err, "%s: face F%d: more than %zu edges in its outer wire",
                            m->path.c_str(), face, cap);
            occt_wire_edge_t w = {};
            w.edge = m->edges.FindIndex(e);
            w.forward = e.Orientation() != TopAbs_REVERSED;
            w.v0 = vertex_id(m, TopExp::FirstVertex(e, Standard_True));
            w.v1 = vertex_id(m, TopExp::LastVertex(e, Standard_True));
            BRep_Tool::Range(e, w.t0, w.t1);
            w.degenerate = BRep_Tool::Degenerated(e);
            w.seam = BRep_Tool::IsClosed(e, F->ff);
            out[(*n)++] = w;
        }
    } catch (const Standard_Failure &e) {
        return fail(err, "%s: face F%d: %s", m->path.c_str(), face, what_of(e).c_str());
    }
    return 0;
}

static int eval_face(const Face &F, double u, double v, double *o)
{
    gp_Pnt P;
    gp_Vec Su, Sv, Suu, Svv, Suv;
    double su = F.reversed ? -1.0 : 1.0;
    F.s->D2(su * u, v, P, Su, Sv, Suu, Svv, Suv);
    const double vals[18] = {P.X(),       P.Y(),       P.Z(),       su * Su.X(), su * Su.Y(),
                             su * Su.Z(), Sv.X(),      Sv.Y(),      Sv.Z(),      Suu.X(),
                             Suu.Y(),     Suu.Z(),     su * Suv.X(), su * Suv.Y(), su * Suv.Z(),
                             Svv.X(),     Svv.Y(),     Svv.Z()};
    for (int k = 0; k < 18; k++) {
        if (!std::isfinite(vals[k]))
            return -1;
        o[k] = vals[k];
    }
    return 0;
}

// Unit outward normal of the face at served (u, v); 0 if degenerate there.
static int normal_at(const Face &F, double u, double v, double nrm[3])
{
    double o[18];
    if (eval_face(F, u, v, o))
        return -1;
    double n0 = o[4] * o[8] - o[5] * o[7], n1 = o[5] * o[6] - o[3] * o[8],
           n2 = o[3] * o[7] - o[4] * o[6];
    double l = std::sqrt(n0 * n0 + n1 * n1 + n2 * n2);
    if (!(l > 0))
        return -1;
    nrm[0] = n0 / l;
    nrm[1] = n1 / l;
    nrm[2] = n2 / l;
    return 0;
}

extern "C" int occt_edge_info(const occt_model_t *m, int edge, occt_edge_info_t *out,
                              char err[OCCT_MSG])
{
    if (edge < 1 || edge > m->edges.Extent())
        return fail(err, "%s: no edge E%d (the model has E1..E%d)", m->path.c_str(), edge,
                    m->edges.Extent());
    try {
        std::memset(out, 0, sizeof *out);
        const TopoDS_Edge &e = TopoDS::Edge(m->edges(edge));
        out->v0 = vertex_id(m, TopExp::FirstVertex(e));
        out->v1 = vertex_id(m, TopExp::LastVertex(e));
        BRep_Tool::Range(e, out->t0, out->t1);
        out->degenerate = BRep_Tool::Degenerated(e);
        out->kink = -1;
        const TopTools_ListOfShape *fl = m->edge_faces.Seek(e);
        std::vector<int> ids;
        if (fl)
            for (TopTools_ListOfShape::Iterator it(*fl); it.More(); it.Next()) {
                int id = m->faces.FindIndex(it.Value());
                if (id > 0 && std::find(ids.begin(), ids.end(), id) == ids.end())
                    ids.push_back(id);
            }
        out->nfaces = (int)ids.size();
        for (size_t k = 0; k < ids.size() && k < 2; k++)
            out->faces[k] = ids[k];
        if (ids.size() >= 2 && !out->degenerate) {
            const Face &A = m->face[(size_t)ids[0] - 1], &B = m->face[(size_t)ids[1] - 1];
            double t0, t1;
            Handle(Geom2d_Curve) ca = BRep_Tool::CurveOnSurface(e, A.ff, t0, t1);
            Handle(Geom2d_Curve) cb = BRep_Tool::CurveOnSurface(e, B.ff, t0, t1);
            if (!ca.IsNull() && !cb.IsNull()) {
                double kmax = 0;
                for (int s = 1; s <= 9; s++) {
                    double t = t0 + (t1 - t0) * s / 10.0;
                    gp_Pnt2d pa = ca->Value(t), pb = cb->Value(t);
                    double na[3], nb[3];
                    if (normal_at(A, A.reversed ? -pa.X() : pa.X(), pa.Y(), na) ||
                        normal_at(B, B.reversed ? -pb.X() : pb.X(), pb.Y(), nb))
                        continue;
                    double c = na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2];
                    c = std::max(-1.0, std::min(1.0, c));
                    kmax = std::max(kmax, std::acos(c) * 180.0 / M_PI);
                }
                out->kink = kmax;
            }
        }
    } catch (const Standard_Failure &x) {
        return fail(err, "%s: edge E%d: %s", m->path.c_str(), edge, what_of(x).c_str());
    }
    return 0;
}

extern "C" int occt_vertex_point(const occt_model_t *m, int vertex, double xyz[3],
                                 char err[OCCT_MSG])
{
    if (vertex < 1 || vertex > m->vertices.Extent())
        return fail(err, "%s: no vertex V%d (the model has V1..V%d)", m->path.c_str(), vertex,
                    m->vertices.Extent());
    try {
        gp_Pnt p = BRep_Tool::Pnt(TopoDS::Vertex(m->vertices(vertex)));
        xyz[0] = p.X();
        xyz[1] = p.Y();
        xyz[2] = p.Z();
    } catch (const Standard_Failure &x) {
        return fail(err, "%s: vertex V%d: %s", m->path.c_str(), vertex, what_of(x).c_str());
    }
    return 0;
}

extern "C" int occt_face_eval(const occt_model_t *m, int face, size_t n, const double *uv,
                              double *out, char err[OCCT_MSG])
{
    const Face *F = face_of(m, face, err);
    if (!F)
        return -1;
    size_t k = 0;
    try {
        for (; k < n; k++)
            if (eval_face(*F, uv[2 * k], uv[2 * k + 1], out + 18 * k))
                return fail(err, "%s: face F%d: evaluation at (u, v) = (%.17g, %.17g) is not finite",
                            m->path.c_str(), face, uv[2 * k], uv[2 * k + 1]);
    } catch (const Standard_Failure &x) {
        return fail(err, "%s: face F%d: evaluation at (u, v) = (%.17g, %.17g) failed: %s",
                    m->path.c_str(), face, uv[2 * k], uv[2 * k + 1], what_of(x).c_str());
    }
    return 0;
}

extern "C" int occt_edge_eval(const occt_model_t *m, int edge, size_t n, const double *t,
                              double *out, char err[OCCT_MSG])
{
    if (edge < 1 || edge > m->edges.Extent())
        return fail(err, "%s: no edge E%d (the model has E1..E%d)", m->path.c_str(), edge,
                    m->edges.Extent());
    size_t k = 0;
    try {
        const TopoDS_Edge &e = TopoDS::Edge(m->edges(edge));
        TopLoc_Location loc;
        double t0, t1;
        Handle(Geom_Curve) c = BRep_Tool::Curve(e, loc, t0, t1);
        if (c.IsNull())
            return fail(err, "%s: edge E%d has no 3-D curve (a collapsed edge)", m->path.c_str(),
                        edge);
        gp_Trsf tr = loc.Transformation();
        for (; k < n; k++) {
            gp_Pnt p;
            gp_Vec d1, d2;
            c->D2(t[k], p, d1, d2);
            p.Transform(tr);
            d1.Transform(tr);
            d2.Transform(tr);
            const double v[9] = {p.X(), p.Y(), p.Z(), d1.X(), d1.Y(), d1.Z(), d2.X(), d2.Y(), d2.Z()};
            for (int q = 0; q < 9; q++)
                out[9 * k + q] = v[q];
        }
    } catch (const Standard_Failure &x) {
        return fail(err, "%s: edge E%d: evaluation at t = %.17g failed: %s", m->path.c_str(), edge,
                    t[k], what_of(x).c_str());
    }
    return 0;
}

extern "C" int occt_wire_pcurve_eval(const occt_model_t *m, int face, size_t k, size_t n,
                                     const double *t, double *out, char err[OCCT_MSG])
{
    const Face *F = face_of(m, face, err);
    if (!F)
        return -1;
    if (k >= F->wire.size())
        return fail(err, "%s: face F%d: no wire edge %zu (its outer wire has %zu)", m->path.c_str(),
                    face, k, F->wire.size());
    size_t i = 0;
    try {
        double t0, t1;
        Handle(Geom2d_Curve) c = BRep_Tool::CurveOnSurface(F->wire[k], F->ff, t0, t1);
        if (c.IsNull())
            return fail(err, "%s: face F%d: wire edge %zu has no pcurve", m->path.c_str(), face, k);
        double su = F->reversed ? -1.0 : 1.0;
        for (; i < n; i++) {
            gp_Pnt2d p;
            gp_Vec2d d1, d2;
            c->D2(t[i], p, d1, d2);
            const double v[6] = {su * p.X(), p.Y(), su * d1.X(), d1.Y(), su * d2.X(), d2.Y()};
            for (int q = 0; q < 6; q++)
                out[6 * i + q] = v[q];
        }
    } catch (const Standard_Failure &x) {
        return fail(err, "%s: face F%d: pcurve of wire edge %zu at t = %.17g failed: %s",
                    m->path.c_str(), face, k, t[i], what_of(x).c_str());
    }
    return 0;
}

extern "C" int occt_face_project(const occt_model_t *m, int face, size_t n, const double *xyz,
                                 double *dist, double *uv, char err[OCCT_MSG])
{
    const Face *F = face_of(m, face, err);
    if (!F)
        return -1;
    size_t i = 0;
    try {
        double u0, u1, v0, v1;
        BRepTools::UVBounds(F->ff, u0, u1, v0, v1);
        double pu = 0.05 * (u1 - u0), pv = 0.05 * (v1 - v0);
        GeomAPI_ProjectPointOnSurf proj;
        proj.Init(F->s, u0 - pu, u1 + pu, v0 - pv, v1 + pv, 1e-12);
        for (; i < n; i++) {
            gp_Pnt P(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
            proj.Perform(P);
            if (!proj.IsDone() || proj.NbPoints() == 0)
                return fail(err, "%s: face F%d: projection of point %zu (%.17g, %.17g, %.17g) "
                            "found no point", m->path.c_str(), face, i, P.X(), P.Y(), P.Z());
            double u, v;
            proj.LowerDistanceParameters(u, v);
            // Newton polish on min |S(u,v) - P|^2 (same OCCT surface).
            for (int it = 0; it < 4; it++) {
                gp_Pnt S;
                gp_Vec Su, Sv, Suu, Svv, Suv;
                F->s->D2(u, v, S, Su, Sv, Suu, Svv, Suv);
                gp_Vec d(P, S);
                double g0 = d.Dot(Su), g1 = d.Dot(Sv);
                double a = Su.Dot(Su) + d.Dot(Suu), b = Su.Dot(Sv) + d.Dot(Suv),
                       c = Sv.Dot(Sv) + d.Dot(Svv);
                double det = a * c - b * b;
                if (!(std::fabs(det) > 0))
                    break;
                double du = (c * g0 - b * g1) / det, dv = (a * g1 - b * g0) / det;
                u -= du;
                v -= dv;
                if (std::fabs(du) + std::fabs(dv) < 1e-17)
                    break;
            }
            gp_Pnt S = F->s->Value(u, v);
            double dd = S.Distance(P);
            double dl = proj.LowerDistance();
            dist[i] = std::min(dd, dl);
            uv[2 * i] = F->reversed ? -u : u;
            uv[2 * i + 1] = v;
        }
    } catch (const Standard_Failure &x) {
        return fail(err, "%s: face F%d: projection of point %zu failed: %s", m->path.c_str(), face,
                    i, what_of(x).c_str());
    }
    return 0;
}
