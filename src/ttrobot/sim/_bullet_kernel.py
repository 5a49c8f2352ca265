"""Our own compiled physics step over Bullet's C API (speed: PyBullet's per-step Python calls cost about what the physics does).

Every physics step of a throw makes the same PyBullet calls: the air's force on the ball, ``stepSimulation``, the
ball's state (two calls), "any contact?" and the arm's six joint states; every control tick three more, the arm's
mass matrix and bias torques and the drives' command. From Python they cost ~11 µs a step beside the step's ~16 µs
of physics, most of it argument parsing and result tuples. :func:`paper_step`, :func:`dynamics` and
:func:`drive_command` make the same commands from compiled code through the C functions the PyBullet module itself
exports (``b3...``, Bullet's ``PhysicsClientC_API``): the same commands, in the same order, to the same physics
client, so the same floats.

Reaching the client: a PyBullet client id is an index into the module's table of client handles
(``sPhysicsClients1`` in ``pybullet.c``), a static symbol. Its address is read from the module file's own ELF symbol
table (the wheel is not stripped), relative to an exported function's. :func:`bullet_c` checks the handle found
against PyBullet's own answers (the number of bodies) and gives None when anything is not as expected (another
build of PyBullet, another platform): the world then keeps PyBullet's Python calls (``World.step``'s other path,
the reference the tests hold this one equal to, float for float). ``TTROBOT_BULLET_C=0`` chooses that path too.

The C functions are called through their addresses (:func:`_cfunc`: a numba intrinsic), not ctypes globals, so the
kernel is cached like the package's other kernels.
"""

from __future__ import annotations

import ctypes
import os
import struct
from dataclasses import dataclass
from functools import cache

import numpy as np
import pybullet as pb
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

# Bullet's status codes (``EnumSharedMemoryServerStatus`` in SharedMemoryPublic.h of PyBullet 3.2.7)
_ACTUAL_STATE_DONE = 21
_STEP_DONE = 26
_CONTACTS_DONE = 39
_INVERSE_DYNAMICS_DONE = 33
_MASS_MATRIX_DONE = 37
_WORLD_FRAME = 2  # EF_WORLD_FRAME
_MAX_CLIENTS = 1024  # MAX_PHYSICS_CLIENTS in pybullet.c

_LL = {types.int64: ir.IntType(64), types.int32: ir.IntType(32), types.float64: ir.DoubleType()}
_P, _I, _V = types.int64, types.int32, types.void


def _cfunc(ret: types.Type, *args: types.Type):  # type: ignore[no-untyped-def]
    """A compiled call of the C function at an address: ``_cfunc(ret, *args)(address, *values)`` (pointers as int64)."""

    def typer(typingctx, fptr, *vals):  # type: ignore[no-untyped-def]
        def codegen(context, builder, signature, llargs):  # type: ignore[no-untyped-def]
            fnty = ir.FunctionType(ir.VoidType() if ret is _V else _LL[ret], [_LL[a] for a in args])
            out = builder.call(builder.inttoptr(llargs[0], fnty.as_pointer()), list(llargs[1:]))
            return context.get_dummy_value() if ret is _V else out

        return ret(types.int64, *args), codegen

    names = ", ".join(f"a{i}" for i in range(len(args)))
    ns: dict[str, object] = {"typer": typer}
    exec(f"def call(typingctx, fptr, {names}):\n    return typer(typingctx, fptr, {names})", ns)  # (fixed arity)
    return intrinsic(ns["call"])


_p_p = _cfunc(_P, _P)
_p_pp = _cfunc(_P, _P, _P)
_p_pi = _cfunc(_P, _P, _I)
_i_p = _cfunc(_I, _P)
_v_pp = _cfunc(_V, _P, _P)
_force = _cfunc(_V, _P, _I, _I, _P, _P, _I)
_state = _cfunc(_I, _P, _P, _P, _P, _P, _P, _P, _P)
_joint = _cfunc(_I, _P, _P, _I, _P)
_mm_init = _cfunc(_P, _P, _I, _P, _I)
_v_pi = _cfunc(_V, _P, _I)
_mm = _cfunc(_I, _P, _P, _P, _P)
_id_init = _cfunc(_P, _P, _I, _P, _I, _P, _P, _I)
_id = _cfunc(_I, _P, _P, _P, _P)
_i_pid = _cfunc(_I, _P, _I, types.float64)
_p_pii = _cfunc(_P, _P, _I, _I)

_FUNCS = ("b3CanSubmitCommand", "b3SubmitClientCommandAndWaitStatus", "b3GetStatusType",
          "b3ApplyExternalForceCommandInit", "b3ApplyExternalForce", "b3InitStepSimulationCommand",
          "b3RequestActualStateCommandInit", "b3GetStatusActualState", "b3InitRequestContactPointInformation",
          "b3GetContactPointInformation", "b3GetJointState", "b3GetNumBodies", "b3CalculateMassMatrixCommandInit",
          "b3CalculateMassMatrixSetFlags", "b3GetStatusMassMatrix", "b3CalculateInverseDynamicsCommandInit2",
          "b3CalculateInverseDynamicsSetFlags", "b3GetStatusInverseDynamicsJointForces", "b3JointControlCommandInit2",
          "b3JointControlSetDesiredVelocity", "b3JointControlSetKd", "b3JointControlSetMaximumForce")
(_CAN, _SUBMIT, _TYPE, _FORCE_INIT, _FORCE, _STEP, _STATE_INIT, _STATE, _CONTACTS_INIT, _CONTACTS, _JOINT,
 _NUM_BODIES, _MM_INIT, _MM_FLAGS, _MM, _ID_INIT, _ID_FLAGS, _ID, _CONTROL_INIT, _SET_VELOCITY, _SET_KD,
 _SET_FORCE) = range(len(_FUNCS))


@njit(cache=True)
def paper_step(fp: np.ndarray, h: int, ball: int, arm: int, joints: np.ndarray, prm: np.ndarray, now: np.ndarray,
               out: np.ndarray, on: np.ndarray, peaks: np.ndarray, watch: np.ndarray, bars: np.ndarray,
               scratch: np.ndarray) -> int:
    """One physics step in the paper's air, as ``World.step`` makes it from Python (the same commands and floats).

    ``now``: the ball's centre and velocity now (6; the velocity at the step time), updated to the next step's.
    ``prm``: the drag's force per unit velocity (-c_air), dt / 2, the drag per unit mass (-k) and g. ``out``: after
    the step, Bullet's ball state (position 3, quaternion 4, stored velocity 3, spin 3), the velocity at the step
    time (3), each joint's angle, speed and motor torque (6 x 3), then 1.0 when a joint passed one of its thresholds
    (``watch``, 6 x 4: ``ArmHandle._watch``), else 0.0. The watch's records as ``ArmHandle.after_step`` keeps them:
    ``peaks`` (2 x 6: each drive's largest |torque| given, ``on``: 1.0 for a drive given one, and each joint's largest
    |speed|) and ``bars`` (6 x 6, ``ArmHandle._bars``: the thresholds lowered to the peaks; a step of every joint within
    them changes nothing). ``scratch``: 16 float64 for the C calls' results. Returns the number of contact points
    (>= 0), or a negative code when Bullet refused a command (-1 step, -2 ball state, -3 contacts, -4 joints)."""
    sp = scratch.ctypes.data
    cmd = _p_p(fp[_FORCE_INIT], h)
    kf = prm[0]
    scratch[0] = kf * now[3]
    scratch[1] = kf * now[4]
    scratch[2] = kf * now[5]
    scratch[3] = now[0]
    scratch[4] = now[1]
    scratch[5] = now[2]
    _force(fp[_FORCE], cmd, ball, -1, sp, sp + 24, _WORLD_FRAME)
    _p_pp(fp[_SUBMIT], h, cmd)
    if _i_p(fp[_CAN], h) == 0:
        return -1
    st = _p_pp(fp[_SUBMIT], h, _p_p(fp[_STEP], h))
    if _i_p(fp[_TYPE], st) != _STEP_DONE:
        return -1
    st = _p_pp(fp[_SUBMIT], h, _p_pi(fp[_STATE_INIT], h, ball))
    if _i_p(fp[_TYPE], st) != _ACTUAL_STATE_DONE:
        return -2
    _state(fp[_STATE], st, 0, 0, 0, 0, sp, sp + 8, 0)
    pq, pqd = _load_i64(sp, 0), _load_i64(sp, 1)
    for i in range(7):
        out[i] = _load_f64(pq, i)
    for i in range(6):
        out[7 + i] = _load_f64(pqd, i)
    hk, k, g = prm[1], prm[2], prm[3]
    vx, vy, vz = out[7], out[8], out[9]
    out[13] = vx + hk * (k * vx)
    out[14] = vy + hk * (k * vy)
    out[15] = vz + hk * (k * vz - g)
    now[0], now[1], now[2] = out[0], out[1], out[2]
    now[3], now[4], now[5] = out[13], out[14], out[15]
    st = _p_pp(fp[_SUBMIT], h, _p_p(fp[_CONTACTS_INIT], h))
    if _i_p(fp[_TYPE], st) != _CONTACTS_DONE:
        return -3
    _v_pp(fp[_CONTACTS], h, sp)
    n = _load_i32(sp, 0)  # (b3ContactInformation.m_numContactPoints)
    out[34] = 0.0
    if arm >= 0:
        st = _p_pp(fp[_SUBMIT], h, _p_pi(fp[_STATE_INIT], h, arm))
        if _i_p(fp[_TYPE], st) != _ACTUAL_STATE_DONE:
            return -4
        past = False
        for j in range(6):
            if _joint(fp[_JOINT], h, st, joints[j], sp) == 0:
                return -4
            qj, vj, tau = scratch[0], scratch[1], scratch[8]
            out[16 + 3 * j] = qj
            out[17 + 3 * j] = vj
            out[18 + 3 * j] = tau
            b, o = bars[j], on[j] != 0.0
            if vj > b[0] or vj < b[1] or qj < b[2] or qj > b[3] or (o and (tau > b[4] or tau < b[5])):
                # past a bar (ArmHandle._past_bar): a new peak lowers the bars to it; past a threshold, the check
                a_v, a_tau = abs(vj), abs(tau) if o else 0.0
                new = False
                if a_tau > peaks[0, j]:
                    peaks[0, j] = a_tau
                    new = True
                if a_v > peaks[1, j]:
                    peaks[1, j] = a_v
                    new = True
                wj = watch[j]
                if new:
                    v, t = min(peaks[1, j], wj[0]), min(peaks[0, j], wj[3])
                    b[0], b[1], b[2], b[3], b[4], b[5] = v, -v, wj[1], wj[2], t, -t
                if a_v > wj[0] or qj < wj[1] or qj > wj[2] or a_tau > wj[3]:
                    past = True
        if past:
            out[34] = 1.0
    return n


@njit(cache=True)
def dynamics(fp: np.ndarray, h: int, arm: int, q: np.ndarray, qd: np.ndarray, zeros: np.ndarray, m: np.ndarray,
             bias: np.ndarray, scratch: np.ndarray) -> int:
    """The arm's mass matrix ``m`` (6 x 6, C order) at ``q`` and its bias torques at ``(q, qd)`` (inverse dynamics at
    zero acceleration ``zeros``), as ``pybullet.calculateMassMatrix`` and ``calculateInverseDynamics`` (flags 0) make
    them: the same commands. Returns 0, or -1 (-2) when Bullet did not give the mass matrix (the bias torques)."""
    sp = scratch.ctypes.data
    cmd = _mm_init(fp[_MM_INIT], h, arm, q.ctypes.data, 6)
    _v_pi(fp[_MM_FLAGS], cmd, 0)
    st = _p_pp(fp[_SUBMIT], h, cmd)
    if _i_p(fp[_TYPE], st) != _MASS_MATRIX_DONE:
        return -1
    _mm(fp[_MM], h, st, sp, 0)
    if _load_i32(sp, 0) != 6:
        return -1
    _mm(fp[_MM], h, st, 0, m.ctypes.data)
    cmd = _id_init(fp[_ID_INIT], h, arm, q.ctypes.data, 6, qd.ctypes.data, zeros.ctypes.data, 6)
    _v_pi(fp[_ID_FLAGS], cmd, 0)
    st = _p_pp(fp[_SUBMIT], h, cmd)
    if _i_p(fp[_TYPE], st) != _INVERSE_DYNAMICS_DONE:
        return -2
    _id(fp[_ID], st, 0, sp, 0)
    if _load_i32(sp, 0) != 6:
        return -2
    _id(fp[_ID], st, 0, 0, bias.ctypes.data)
    return 0


@njit(cache=True)
def drive_command(fp: np.ndarray, h: int, arm: int, dofs: np.ndarray, tau: np.ndarray, peak: np.ndarray,
                  top_speed: np.ndarray, on: np.ndarray) -> int:
    """``ArmHandle.command_torques``' drives, in one call: each joint's velocity motor with the target
    ``sign(tau) v_max`` and the force limit ``|tau|`` clipped to the peak (an idle drive for a zero torque, no torque
    at all for a command with a NaN or an infinity), sent as ``pybullet.setJointMotorControlArray`` sends it in
    velocity mode (``dofs``: the joints' velocity indices; the gain kd at its default 1.0). ``on``: 1.0 per drive
    given a torque, else 0.0. Returns 1 when every drive is on, 0 when one is idle, -1 when Bullet refused."""
    ok = True
    s = 0.0
    for i in range(6):
        s += tau[i] * tau[i]
    if not np.isfinite(s):
        ok = False
    cmd = _p_pii(fp[_CONTROL_INIT], h, arm, 0)  # CONTROL_MODE_VELOCITY
    every = 1
    for i in range(6):
        x = tau[i] if ok else 0.0
        hi = peak[i]
        if x > 0.0:
            force, target, on[i] = (hi if x > hi else x), top_speed[i], 1.0
        elif x < 0.0:
            force, target, on[i] = (hi if -x > hi else -x), -top_speed[i], 1.0
        else:
            force, target, on[i] = 0.0, 0.0, 0.0
            every = 0
        u = dofs[i]
        _i_pid(fp[_SET_VELOCITY], cmd, u, target)
        _i_pid(fp[_SET_KD], cmd, u, 1.0)
        _i_pid(fp[_SET_FORCE], cmd, u, force)
    st = _p_pp(fp[_SUBMIT], h, cmd)
    if st == 0:
        return -1
    return every


def _load(ll: ir.Type, nb_type: types.Type):  # type: ignore[no-untyped-def]
    """A compiled load of ``ptr[i]`` (``ptr`` a C pointer as int64) of one C type."""

    def typer(typingctx, ptr, i):  # type: ignore[no-untyped-def]
        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            p = builder.inttoptr(args[0], ll.as_pointer())
            return builder.load(builder.gep(p, [args[1]]))

        return nb_type(types.int64, types.int64), codegen

    return intrinsic(typer)


_load_f64 = _load(ir.DoubleType(), types.float64)
_load_i64 = _load(ir.IntType(64), types.int64)
_load_i32 = _load(ir.IntType(32), types.int32)


def _elf_symbols(path: str, names: set[str]) -> dict[str, tuple[int, int]]:
    """The values and sizes of the named symbols in an ELF64 file's symbol tables (.symtab and .dynsym), by name."""
    out: dict[str, tuple[int, int]] = {}
    with open(path, "rb") as f:
        head = f.read(64)
        if head[:4] != b"\x7fELF" or head[4] != 2 or head[5] != 1:
            return out  # not a little-endian ELF64
        shoff, = struct.unpack_from("<Q", head, 0x28)
        shentsize, shnum = struct.unpack_from("<HH", head, 0x3A)
        f.seek(shoff)
        table = f.read(shentsize * shnum)
        sections = [struct.unpack_from("<IIQQQQIIQQ", table, i * shentsize) for i in range(shnum)]
        for s in sections:
            if s[1] not in (2, 11):  # SHT_SYMTAB, SHT_DYNSYM
                continue
            strtab = sections[s[6]]
            f.seek(strtab[4])
            strings = f.read(strtab[5])
            f.seek(s[4])
            syms = f.read(s[5])
            for i in range(0, len(syms) - 23, 24):
                name_at, _, _, _, value, size = struct.unpack_from("<IBBHQQ", syms, i)
                name = strings[name_at:strings.find(b"\0", name_at)].decode(errors="replace")
                if name in names and value:
                    out[name] = (value, size)
    return out


@dataclass(frozen=True)
class BulletC:
    """The PyBullet module's C functions (their addresses, in :data:`_FUNCS`' order) and its table of client handles."""

    functions: np.ndarray
    clients_at: int

    def handle(self, client: int) -> int | None:
        """The client's handle, checked against PyBullet's own count of its bodies; None when it does not answer so."""
        if not 0 <= client < _MAX_CLIENTS:
            return None
        h = ctypes.c_void_p.from_address(self.clients_at + 8 * client).value
        if not h:
            return None
        lib = ctypes.CDLL(pb.__file__)
        lib.b3GetNumBodies.restype = ctypes.c_int
        lib.b3GetNumBodies.argtypes = [ctypes.c_void_p]
        lib.b3CanSubmitCommand.restype = ctypes.c_int
        lib.b3CanSubmitCommand.argtypes = [ctypes.c_void_p]
        if not lib.b3CanSubmitCommand(h) or lib.b3GetNumBodies(h) != pb.getNumBodies(physicsClientId=client):
            return None
        return int(h)


@cache
def bullet_c() -> BulletC | None:
    """The PyBullet module's C side (once per process), or None (another build, or ``TTROBOT_BULLET_C=0``)."""
    if os.environ.get("TTROBOT_BULLET_C", "1") == "0":
        return None
    path = pb.__file__
    try:
        syms = _elf_symbols(path, {"sPhysicsClients1", *_FUNCS})
        lib = ctypes.CDLL(path)
        table = syms.get("sPhysicsClients1")
        if table is None or table[1] != 8 * _MAX_CLIENTS or any(n not in syms for n in _FUNCS):
            return None  # not pybullet.c's table of 1024 handles, or a function missing
        addrs = [ctypes.cast(getattr(lib, n), ctypes.c_void_p).value for n in _FUNCS]
    except (OSError, AttributeError, struct.error, ValueError):
        return None
    base = {a - syms[n][0] for a, n in zip(addrs, _FUNCS) if a}
    if len(base) != 1 or None in addrs:  # every function where the symbol table says, relative to one load address
        return None
    return BulletC(np.array(addrs, dtype=np.int64), base.pop() + table[0])
