// pin-dem model-term generator: Pinocchio's own algorithms templated on casadi::SX.
//
// Reads a kinematic tree (written by pin_dem.casadi_terms.model_text): its structure (joint
// types, parents, unaligned axes, the frame's parent joint) is fixed, its numbers are not:
// every joint placement, body inertia and the frame placement become symbols, so one
// generated function serves every model of that structure. Rebuilds the Pinocchio model with
// addJoint / appendBodyToJoint / addFrame, casts it to casadi::SX, replaces each
// jointPlacements[i], inertias[i] and the frame placement by symbols and saves
//
//   terms(q[nq], v[nv], theta[22 njoints + 12]) -> (M[nv x nv], nle[nv], pos[3],
//         rot[3 x 3], J[6 x nv], acc[6], C[nv x nv], dJ[6 x nv])
//
// theta per joint: placement R (row-major 9) and t (3) [m], mass [kg], centre of mass in the
// joint frame (3) [m], rotational inertia about the centre of mass Ixx Ixy Iyy Ixz Iyz Izz
// [kg m^2]; then the frame placement R (9), t (3) [m].
// M from crba (symmetrised), nle = C(q, v) v (+ g, zero here) from nonLinearEffects, and for
// the one frame given: its placement, its LOCAL_WORLD_ALIGNED Jacobian [linear; angular] and
// its classical acceleration at qddot = 0 [linear; angular] (the drift J_dot v); C the
// Coriolis matrix of computeCoriolisMatrix and dJ the frame Jacobian's time variation
// (LOCAL_WORLD_ALIGNED; both assume constant joint motion subspaces: exact for revolute
// joints, not for SphericalZYX, see pin_dem.dem.revolute_zyx_twin).
//
// With a third argument it also saves, for the configuration space of the same joint tree,
//
//   lie(q[nq], omega[nv]) -> (q_next[nq] = integrate(q, omega), Jr[nv x nv] =
//         dIntegrate(q, omega, ARG1))
//
// (Pinocchio's integrate on the joints' Lie groups: the free-flyer's quaternion and the planar
// root's (cos, sin); Jr the right Jacobian w.r.t. the increment, pin_dem.integrators' RKMK).
// Joint types: RX RY RZ RU (revolute, unaligned axis), SZYX, PL (planar root), FF (free-flyer).
//
// usage: pin_dem_casadi_gen MODEL.txt OUT.casadi [LIE.casadi]
#include <pinocchio/autodiff/casadi.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>

#include <casadi/casadi.hpp>

#include <fstream>
#include <iostream>
#include <stdexcept>
#include <string>

namespace pin = pinocchio;

static pin::SE3 read_se3(std::istream & in)
{
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      in >> R(i, j);
  in >> t[0] >> t[1] >> t[2];
  return pin::SE3(R, t);
}

static pin::Inertia read_inertia(std::istream & in)
{
  double m, cx, cy, cz, xx, xy, yy, xz, yz, zz;
  in >> m >> cx >> cy >> cz >> xx >> xy >> yy >> xz >> yz >> zz;
  Eigen::Matrix3d I;
  I << xx, xy, xz, xy, yy, yz, xz, yz, zz;
  return pin::Inertia(m, Eigen::Vector3d(cx, cy, cz), I);
}

static pin::Model read_model(std::istream & in)
{
  std::string magic, word;
  int version = 0, njoints = 0;
  in >> magic >> version;
  if (magic != "pin-dem-model" || version != 1)
    throw std::runtime_error("not a pin-dem-model 1 file");
  pin::Model model;
  model.gravity.setZero();
  in >> word >> njoints;
  for (int i = 0; i < njoints; ++i)
  {
    std::string type;
    int parent;
    in >> word >> type >> parent;
    const pin::SE3 placement = read_se3(in);
    const pin::Inertia inertia = read_inertia(in);
    const std::string name = "j" + std::to_string(i + 1);
    pin::JointIndex id;
    if (type == "RX")
      id = model.addJoint(parent, pin::JointModelRX(), placement, name);
    else if (type == "RY")
      id = model.addJoint(parent, pin::JointModelRY(), placement, name);
    else if (type == "RZ")
      id = model.addJoint(parent, pin::JointModelRZ(), placement, name);
    else if (type == "RU")
    {
      Eigen::Vector3d axis;
      in >> axis[0] >> axis[1] >> axis[2];
      id = model.addJoint(parent, pin::JointModelRevoluteUnaligned(axis), placement, name);
    }
    else if (type == "SZYX")
      id = model.addJoint(parent, pin::JointModelSphericalZYX(), placement, name);
    else if (type == "PL")
      id = model.addJoint(parent, pin::JointModelPlanar(), placement, name);
    else if (type == "FF")
      id = model.addJoint(parent, pin::JointModelFreeFlyer(), placement, name);
    else
      throw std::runtime_error("unsupported joint type " + type);
    model.appendBodyToJoint(id, inertia, pin::SE3::Identity());
  }
  int parent;
  in >> word >> parent;
  if (word != "frame")
    throw std::runtime_error("expected the frame line");
  const pin::SE3 fplace = read_se3(in);
  model.addFrame(pin::Frame("ee", parent, 0, fplace, pin::OP_FRAME));
  if (!in)
    throw std::runtime_error("truncated model file");
  return model;
}

int main(int argc, char ** argv)
{
  if (argc != 3 && argc != 4)
  {
    std::cerr << "usage: " << argv[0] << " MODEL.txt OUT.casadi [LIE.casadi]\n";
    return 2;
  }
  try
  {
    std::ifstream in(argv[1]);
    if (!in)
      throw std::runtime_error(std::string("cannot read ") + argv[1]);
    const pin::Model model = read_model(in);
    typedef casadi::SX SX;
    typedef pin::ModelTpl<SX> ADModel;
    typedef ADModel::Data ADData;
    ADModel ad = model.cast<SX>();
    const int nj = static_cast<int>(model.njoints) - 1;
    SX th_sx = SX::sym("theta", 22 * nj + 12);
    Eigen::Matrix<SX, Eigen::Dynamic, 1> th(22 * nj + 12);
    pin::casadi::copy(th_sx, th);
    typedef Eigen::Matrix<SX, 3, 3> Mat3;
    typedef Eigen::Matrix<SX, 3, 1> Vec3;
    auto se3_at = [&th](int o) {
      Mat3 R;
      Vec3 t;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          R(i, j) = th[o + 3 * i + j];
      for (int i = 0; i < 3; ++i)
        t[i] = th[o + 9 + i];
      return pin::SE3Tpl<SX>(R, t);
    };
    for (int i = 0; i < nj; ++i)
    {
      const int o = 22 * i;
      ad.jointPlacements[i + 1] = se3_at(o);
      Vec3 c(th[o + 13], th[o + 14], th[o + 15]);
      Mat3 I;
      I << th[o + 16], th[o + 17], th[o + 19], th[o + 17], th[o + 18], th[o + 20], th[o + 19],
        th[o + 20], th[o + 21];
      ad.inertias[i + 1] = pin::InertiaTpl<SX>(th[o + 12], c, I);
    }
    ADData d_m(ad), d_n(ad), d_k(ad), d_c(ad), d_d(ad);
    const pin::FrameIndex ee = ad.getFrameId("ee");
    ad.frames[ee].placement = se3_at(22 * nj);

    SX q_sx = SX::sym("q", model.nq), v_sx = SX::sym("v", model.nv);
    ADModel::ConfigVectorType q(model.nq);
    ADModel::TangentVectorType v(model.nv), a(model.nv);
    pin::casadi::copy(q_sx, q);
    pin::casadi::copy(v_sx, v);
    a.setZero();

    pin::crba(ad, d_m, q);
    d_m.M.triangularView<Eigen::StrictlyLower>() = d_m.M.transpose().triangularView<Eigen::StrictlyLower>();
    pin::nonLinearEffects(ad, d_n, q, v);

    pin::forwardKinematics(ad, d_k, q, v, a);
    pin::computeJointJacobians(ad, d_k, q);
    pin::updateFramePlacements(ad, d_k);
    ADData::Matrix6x J(6, model.nv);
    J.setZero();
    pin::getFrameJacobian(ad, d_k, ee, pin::LOCAL_WORLD_ALIGNED, J);
    const pin::MotionTpl<SX> acc =
      pin::getFrameClassicalAcceleration(ad, d_k, ee, pin::LOCAL_WORLD_ALIGNED);
    Eigen::Matrix<SX, 6, 1> acc6 = acc.toVector();

    pin::computeCoriolisMatrix(ad, d_c, q, v);
    pin::computeJointJacobiansTimeVariation(ad, d_d, q, v);
    pin::updateFramePlacements(ad, d_d);
    ADData::Matrix6x dJ(6, model.nv);
    dJ.setZero();
    pin::getFrameJacobianTimeVariation(ad, d_d, ee, pin::LOCAL_WORLD_ALIGNED, dJ);

    SX M_sx, nle_sx, pos_sx, rot_sx, J_sx, acc_sx, C_sx, dJ_sx;
    pin::casadi::copy(d_c.C, C_sx);
    pin::casadi::copy(dJ, dJ_sx);
    pin::casadi::copy(d_m.M, M_sx);
    pin::casadi::copy(d_n.nle, nle_sx);
    pin::casadi::copy(d_k.oMf[ee].translation(), pos_sx);
    pin::casadi::copy(d_k.oMf[ee].rotation(), rot_sx);
    pin::casadi::copy(J, J_sx);
    pin::casadi::copy(acc6, acc_sx);
    casadi::Function f("terms", {q_sx, v_sx, th_sx},
                       {M_sx, nle_sx, pos_sx, rot_sx, J_sx, acc_sx, C_sx, dJ_sx}, {"q", "v", "theta"},
                       {"M", "nle", "pos", "rot", "J", "acc", "C", "dJ"});
    f.save(argv[2]);

    if (argc == 4)
    {
      SX qi_sx = SX::sym("q", model.nq), om_sx = SX::sym("omega", model.nv);
      ADModel::ConfigVectorType qi(model.nq), qn(model.nq);
      ADModel::TangentVectorType om(model.nv);
      pin::casadi::copy(qi_sx, qi);
      pin::casadi::copy(om_sx, om);
      pin::integrate(ad, qi, om, qn);
      Eigen::Matrix<SX, Eigen::Dynamic, Eigen::Dynamic> Jr(model.nv, model.nv);
      Jr.setZero();
      pin::dIntegrate(ad, qi, om, Jr, pin::ARG1);
      SX qn_sx, Jr_sx;
      pin::casadi::copy(qn, qn_sx);
      pin::casadi::copy(Jr, Jr_sx);
      casadi::Function lie("lie", {qi_sx, om_sx}, {qn_sx, Jr_sx}, {"q", "omega"},
                           {"q_next", "Jr"});
      lie.save(argv[3]);
    }
  }
  catch (const std::exception & e)
  {
    std::cerr << "pin_dem_casadi_gen: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
