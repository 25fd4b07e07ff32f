"""The `fast` backend: every house of a district stepped at once, in arrays, after CityLearn's
pre-roll.

CityLearn stays the reference and does what happens once per episode: it builds the district
(drawing device parameters from its seeded random state), resets, and runs the pre-roll (which
also covers its LSTM look-back warm-up). At the period's first hour `FastDistrict.start` reads
the state CityLearn reached (battery SOC and degraded capacity, each LSTM's input history and
hidden state) and the parameters of the built objects (heat-pump efficiencies and target
temperatures, DHW heater, battery curves, losses and degradation, PV profile, LSTM weights and
input normalisation), never re-drawn; from there on each hour is a handful of array operations
over the N houses plus one block-diagonal `torch.lstm` call.

It follows CityLearn 3.0.2's control flow for the devices coordbench drives (heat pump on one
side, battery; DHW heater serving the dataset's demand, idle thermal stores, no outages, no EVs):
the COP clamp to 20, the two fixed-point passes of the battery's efficiency and limits, its
capacity-power and power-efficiency curves (searchsorted lookups), self-discharge and capacity
fade, and CityLearn's float32 storage of series values. Parity with CityLearn is tested
(tests/test_fast_backend.py) and measured (benchmarks/fast_backend.py).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from .hvac import hvac_device
from .threads import torch_threads

_TINY = 1e-6  # CityLearn's ZERO_DIVISION_PLACEHOLDER


def _cop(eff: np.ndarray, target_c: np.ndarray, t_out_c: float, heating: bool) -> np.ndarray:
    """Carnot COP with CityLearn's clamp: 20 where negative or above 20 (and where infinite)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if heating:
            cop = eff * (target_c + 273.15) / (target_c - t_out_c)
        else:
            cop = eff * (target_c + 273.15) / (t_out_c - target_c)
    return np.where((cop < 0) | (cop > 20), 20.0, cop)


def _interp(curve_x: np.ndarray, curve_y: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, ...]:
    """The segment of CityLearn's piecewise-linear curve that x falls in, per house: curves
    (N, P), x (E, N) -> its end points (x0, x1, y0, y1), each (E, N)."""
    n, p = curve_x.shape
    idx = np.count_nonzero(curve_x < x[..., None], axis=-1) - 1  # searchsorted(side="left") - 1, per row
    idx = np.minimum(p - 2, np.maximum(0, idx))
    rows = np.arange(n)
    x0, x1, y0, y1 = curve_x[rows, idx], curve_x[rows, idx + 1], curve_y[rows, idx], curve_y[rows, idx + 1]
    return x0, x1, y0, y1


class Unsupported(ValueError):
    """A district the fast backend does not simulate (CityLearn's own step, backend="citylearn", does)."""

    def __init__(self, what: str):
        super().__init__(f"{what}; use backend='citylearn' (--backend citylearn)")


def _cell(gates: torch.Tensor, c: torch.Tensor, hh: int) -> tuple[torch.Tensor, torch.Tensor]:
    """One LSTM cell update from its pre-activation gates (..., 4H) and cell state (..., H) ->
    (h, c). PyTorch's gate order: input, forget, cell, output; one sigmoid for all four (the cell
    gate's is unused); chunk/narrow, not indexing: at these sizes a tensor index costs more than
    the arithmetic."""
    i_gate, f_gate, _, o_gate = torch.sigmoid(gates).chunk(4, -1)
    c = torch.addcmul(f_gate * c, i_gate, torch.tanh(gates.narrow(-1, 2 * hh, hh)))
    return o_gate * torch.tanh(c), c


class HouseLSTMs:
    """Every house's own LSTM (CityLearn's `l_lstm` and output layer), weights stacked over the
    houses, run for E copies at once, so the cost grows with N, not with N^2 as the block-diagonal
    module's does. Used for E > 1 copies and the `stacked` backend (at one copy `fast` keeps the
    block module: it is CityLearn's arithmetic bit for bit); it differs from each house's own
    module by float rounding only: within 1e-3 K over a month (4.9e-4 K at most on vermont25 with
    8 copies under random actions, benchmarks/fast_backend.py).

    Fewer than `WAVEFRONT_BELOW` copies: the layers run as a wavefront. In wave k layer j takes
    look-back hour k - j, so one batched matmul of every layer's hidden state, [h_0 .. h_{L-1}]
    (N, E, L*H), with a block-bidiagonal weight (W_hh_j on the diagonal, W_ih_j above it) gives
    all layers' gates: T + L - 1 waves per call instead of T * L steps, where per-call overhead is
    the cost (vermont25, 1 copy: 0.44 against 0.72 ms a call). Many copies: layer by layer, as
    torch does, since the wavefront's matmul is 4/3 the arithmetic (64 copies: 4.7 against 5.6 ms;
    benchmarks/fast_backend.py prints both paths against the copies)."""

    WAVEFRONT_BELOW = 16  # copies; about where the two paths cost the same (vermont25, 2 cores)

    def __init__(self, dynamics: list):
        d0 = dynamics[0]
        self.hidden, self.n_layers = h, n_layers = d0.hidden_size, d0.num_layers
        stack = lambda get: torch.stack([get(d).detach() for d in dynamics])  # noqa: E731
        lstm = lambda name: stack(lambda d: getattr(d.l_lstm, name))  # noqa: E731
        n, g = len(dynamics), 4 * h
        # Per layer: W_ih (N, in, 4H), W_hh (N, H, 4H), both biases summed (N, 1, 4H).
        self.layers = [(lstm(f"weight_ih_l{j}").transpose(1, 2).contiguous(),
                        lstm(f"weight_hh_l{j}").transpose(1, 2).contiguous(),
                        (lstm(f"bias_ih_l{j}") + lstm(f"bias_hh_l{j}"))[:, None]) for j in range(n_layers)]
        # The wavefront's weight (N, L*H, L*4H): W_hh_j in block (j, j), W_ih_j in block (j - 1, j).
        self.w = torch.zeros(n, n_layers * h, n_layers * g)
        for j, (w_ih, w_hh, _) in enumerate(self.layers):
            self.w[:, j * h:(j + 1) * h, j * g:(j + 1) * g] = w_hh
            if j:
                self.w[:, (j - 1) * h:j * h, j * g:(j + 1) * g] = w_ih
        self.bias = torch.cat([b for _, _, b in self.layers], dim=1)  # (N, L, 4H)
        self.head_w = stack(lambda d: d.l_linear.weight).transpose(1, 2).contiguous()  # (N, H, 1)
        self.head_b = stack(lambda d: d.l_linear.bias)[:, None]  # (N, 1, 1)

    def __call__(self, x: torch.Tensor, state: tuple, wavefront: bool | None = None) -> tuple[torch.Tensor, tuple]:
        """x (N, E, lookback, F) normalised inputs, state (h, c) each (layers, N, E, H) ->
        (normalised temperature (N, E), new state). `wavefront` picks the path (default: by E)."""
        if wavefront is None:
            wavefront = x.shape[1] < self.WAVEFRONT_BELOW
        return self._wavefront(x, state) if wavefront else self._by_layer(x, state)

    def _by_layer(self, x: torch.Tensor, state: tuple) -> tuple[torch.Tensor, tuple]:
        n, e, steps, _ = x.shape
        hs, cs, hh = [], [], self.hidden
        for j, (w_ih, w_hh, bias) in enumerate(self.layers):
            gates_x = torch.baddbmm(bias, x.reshape(n, e * steps, -1), w_ih).reshape(n, e, steps, -1)
            h, c = state[0][j], state[1][j]
            outs = []
            for gx in gates_x.unbind(2):
                h, c = _cell(torch.baddbmm(gx, h, w_hh), c, hh)
                outs.append(h)
            x = torch.stack(outs, dim=2)
            hs.append(h)
            cs.append(c)
        out = torch.baddbmm(self.head_b, x[:, :, -1], self.head_w)[..., 0]  # (N, E)
        return out, (torch.stack(hs), torch.stack(cs))

    def _wavefront(self, x: torch.Tensor, state: tuple) -> tuple[torch.Tensor, tuple]:
        n, e, steps, _ = x.shape
        hh, n_layers = self.hidden, self.n_layers
        g = 4 * hh
        waves = steps + n_layers - 1
        # Each wave's additive gate term (waves, N, E, L, 4H): layer 0's input gates while it
        # runs (0 after), every other layer's bias.
        w_ih0, _, bias0 = self.layers[0]
        add = self.bias[None, :, None].expand(waves, n, e, n_layers, g).clone()
        add[:steps, :, :, 0] = torch.baddbmm(bias0, x.reshape(n, e * steps, -1), w_ih0) \
            .reshape(n, e, steps, g).permute(2, 0, 1, 3)
        add[steps:, :, :, 0] = 0.0
        adds = add.view(waves, n, e, n_layers * g).unbind(0)
        h = state[0].permute(1, 2, 0, 3).reshape(n, e, n_layers * hh)
        c = state[1].permute(1, 2, 0, 3).contiguous()  # (N, E, L, H)
        for k in range(waves):
            h_new, c_new = _cell(torch.baddbmm(adds[k], h, self.w).view(n, e, n_layers, g), c, hh)
            # Layers first..last run in wave k; the others keep their state (not started, or done).
            first, last = max(0, k - steps + 1), min(k, n_layers - 1)
            for start, count in ((0, first), (last + 1, n_layers - 1 - last)):
                if count > 0:
                    h_new.narrow(2, start, count).copy_(h.view(n, e, n_layers, hh).narrow(2, start, count))
                    c_new.narrow(2, start, count).copy_(c.narrow(2, start, count))
            h, c = h_new.view(n, e, n_layers * hh), c_new
        h = h.view(n, e, n_layers, hh)
        out = torch.baddbmm(self.head_b, h[:, :, -1], self.head_w)[..., 0]  # (N, E)
        return out, (h.permute(2, 0, 1, 3).contiguous(), c.permute(2, 0, 1, 3).contiguous())


class FastDistrict:
    """The N houses of one CityLearnEnv, stepped together from the hour `start` is called at, in
    E copies (`copies`): state arrays are (E, N), every copy starts from CityLearn's state and the
    copies differ only by their actions. The houses' parameters are shared, (N,)."""

    def __init__(self, cl_env, block_lstm, copies: int = 1, exact: bool = True):
        if not isinstance(copies, int) or copies < 1:
            raise ValueError(f"copies must be a positive integer, got {copies!r}")
        self.copies = copies
        # One copy, exact: the block-diagonal module, CityLearn's arithmetic bit for bit (its cost
        # grows as N^2). Otherwise `HouseLSTMs`, linear in N, equal up to float rounding.
        self.exact = exact and copies == 1
        self.cl = cl_env
        self.buildings = list(cl_env.buildings)
        self._block_lstm = block_lstm  # buildings -> their LSTMs as one block-diagonal torch.nn.LSTM
        b = self.buildings
        self.n = len(b)
        step_h = cl_env.seconds_per_time_step / 3600.0
        if step_h != 1.0 or any(float(x.electrical_storage.time_step_ratio) != 1.0 for x in b):
            raise Unsupported("the fast backend simulates hourly steps only")
        self.step_h = step_h
        for x in b:
            if x.simulate_power_outage or x.electric_vehicle_chargers or x.deferrable_appliances or \
                    getattr(x, "_charging_constraints_enabled", False):
                raise Unsupported(f"{x.name}: outages, EV chargers, deferrable loads and charging constraints are not "
                                 "simulated by the fast backend")
            if type(x.dhw_device).__name__ != "ElectricHeater":
                raise Unsupported(f"{x.name}: the fast backend simulates electric DHW heaters only")
        arr = lambda f: np.array([f(x) for x in b], dtype=float)  # noqa: E731
        self.hp = {side: {"p": arr(lambda x: hvac_device(x, side).nominal_power),
                          "eff": arr(lambda x: hvac_device(x, side).efficiency),
                          "target": arr(lambda x: getattr(hvac_device(x, side), f"target_{side}_temperature"))}
                   for side in ("heating", "cooling")}
        self.dhw_p, self.dhw_eff = arr(lambda x: x.dhw_device.nominal_power), arr(lambda x: x.dhw_device.efficiency)
        es = [x.electrical_storage for x in b]
        self.cap = np.array([s.capacity for s in es], dtype=float)
        self.bat_p = np.array([s.nominal_power for s in es], dtype=float)
        self.loss = np.array([s.loss_coefficient for s in es], dtype=float)  # per step
        self.fade = np.array([s.capacity_loss_coefficient for s in es], dtype=float)
        self.min_soc = np.array([s._minimum_soc() for s in es], dtype=float)
        self.dod = np.array([s.depth_of_discharge for s in es], dtype=float)
        self.cp_x = np.stack([s.capacity_power_curve[0] for s in es]).astype(float)
        self.cp_y = np.stack([s.capacity_power_curve[1] for s in es]).astype(float)
        self.pe_x = np.stack([s.power_efficiency_curve[0] for s in es]).astype(float)
        self.pe_y = np.stack([s.power_efficiency_curve[1] for s in es]).astype(float)
        self.lstm = [x for x in b if getattr(x, "dynamics", None) is not None]
        if len(self.lstm) != self.n:
            raise Unsupported("the fast backend needs an LSTM thermal model in every house")

    # -- episode ------------------------------------------------------------------------------

    def start(self) -> None:
        """Read CityLearn's state at its current time step (the period's first hour, after the
        pre-roll), the start of every copy."""
        b = self.buildings
        self.t = int(self.cl.time_step)
        t = self.t
        e = self.copies
        es = [x.electrical_storage for x in b]
        self.soc = np.tile(np.array([s.soc[t] for s in es], dtype=np.float32), (e, 1))
        self.degraded = np.tile(np.array([s.degraded_capacity for s in es], dtype=float), (e, 1))
        self.hvac_mode = np.stack([np.asarray(x.energy_simulation.hvac_mode) for x in b], axis=1)
        self.t_out = np.asarray(b[0].weather.outdoor_dry_bulb_temperature, dtype=float)
        self.dhw_demand = np.stack([np.asarray(x.energy_simulation.dhw_demand) for x in b], axis=1)
        self.nsl = np.stack([np.asarray(x.energy_simulation.non_shiftable_load) for x in b], axis=1)
        self.solar = np.stack([np.asarray(x._Building__solar_generation) for x in b], axis=1)  # negative, kWh
        # LSTM inputs: each house's normalised history (F, lookback + 1) and hidden state.
        d0 = self.lstm[0].dynamics
        self.names = list(d0.input_observation_names)
        if any(list(x.dynamics.input_observation_names) != self.names for x in self.lstm):
            raise Unsupported("the fast backend needs the same LSTM inputs in every house")
        self.lookback = d0.lookback
        self.ix_temp = self.names.index("indoor_dry_bulb_temperature")
        self.lo = np.array([x.dynamics.input_normalization_minimum for x in self.lstm], dtype=float)  # (N, F)
        self.hi = np.array([x.dynamics.input_normalization_maximum for x in self.lstm], dtype=float)
        history = np.array([[list(h) for h in x.dynamics._model_input] for x in self.lstm], dtype=float)
        self.history = np.tile(history, (e, 1, 1, 1))  # (E, N, F, lookback + 1)
        if any(x.dynamics.dropout.p != 0 for x in self.lstm):
            raise Unsupported("the fast backend needs LSTM models without dropout")
        self.start_lstms()
        self.ix_cool, self.ix_heat = self.names.index("cooling_demand"), self.names.index("heating_demand")
        self.inputs = self._exogenous_inputs()

    def start_lstms(self) -> None:
        """The LSTM modules and each copy's hidden state, from the models of `self.lstm` (their
        weights and CityLearn's hidden state at the current hour)."""
        # One block-diagonal LSTM call for every house is bit for bit each house's own LSTM (on
        # vermont25 it was as fast as calls over groups of 5, and 3x faster than 25 calls).
        self.module = self._block_lstm(self.lstm) if self.exact else None
        self.heads = [(x.dynamics.l_linear.weight, x.dynamics.l_linear.bias) for x in self.lstm]
        hidden = [x.dynamics._hidden_state for x in self.lstm]  # per house (h, c), each (layers, 1, H)
        if self.exact:  # (layers, 1, N * H): the block module's layout
            self.state = tuple(torch.cat([hc[j].data for hc in hidden], dim=-1) for j in (0, 1))
        else:  # (layers, N, E, H): every copy starts from CityLearn's state
            self.houses = HouseLSTMs([x.dynamics for x in self.lstm])
            self.state = tuple(torch.stack([hc[j].data[:, 0] for hc in hidden], dim=1)[:, :, None]
                               .repeat(1, 1, self.copies, 1) for j in (0, 1))

    def _exogenous_inputs(self) -> np.ndarray:
        """Every LSTM input normalised as CityLearn normalises it, per hour, house and input
        (T, N, F), computed once per episode; the devices' outputs and the temperature, which the
        step fills in, are 0 here. Periodic inputs are sin/cos of value / max, as CityLearn's
        observations give them."""
        periodic = self.buildings[0].get_periodic_observation_metadata()
        sources = [dict(x._energy_simulation_observation_sources) | dict(x._weather_observation_sources)
                   | {"occupant_count": x.energy_simulation.occupant_count} for x in self.buildings]
        out = np.zeros((len(self.t_out), self.n, len(self.names)))
        for j, name in enumerate(self.names):
            if j in (self.ix_cool, self.ix_heat, self.ix_temp):
                continue
            base = name[:-4] if name.endswith(("_sin", "_cos")) and name[:-4] in periodic else name
            values = np.stack([np.asarray(src[base]) for src in sources], axis=1).astype(float)
            if base != name:
                angle = 2 * np.pi * values / max(periodic[base])
                values = np.sin(angle) if name.endswith("_sin") else np.cos(angle)
            out[:, :, j] = (values - self.lo[:, j]) / (self.hi[:, j] - self.lo[:, j])
        return out

    # -- one hour -----------------------------------------------------------------------------

    def step(self, hvac: np.ndarray, battery: np.ndarray) -> dict[str, np.ndarray]:
        """Apply CityLearn-unit actions (E, N) (hvac signed power fractions, battery fractions of
        nominal power) for the current hour; returns what `simulation.read_step` reads, each (E, N),
        then advances."""
        t = self.t
        t_out = self.t_out[t]
        hvac = np.asarray(hvac, dtype=float)
        u_cool, u_heat = np.abs(np.minimum(hvac, 0.0)), np.abs(np.maximum(hvac, 0.0))
        mode = self.hvac_mode[t]
        out = {}
        for side, u, allowed in (("cooling", u_cool, (mode == 1) | (mode == 3)),
                                 ("heating", u_heat, (mode == 2) | (mode == 3))):
            hp = self.hp[side]
            cop = _cop(hp["eff"], hp["target"], t_out, side == "heating")
            power = u * hp["p"] * self.step_h if side == "cooling" else u * hp["p"]  # CityLearn's order
            demand = np.where(allowed, np.minimum(power, hp["p"]) * cop, 0.0)
            demand = demand.astype(np.float32).astype(float)  # stored in a float32 series, read back
            output = np.minimum(demand, hp["p"] * cop)
            out[side] = output.astype(np.float32)  # what the LSTM reads back
            out[f"{side}_kwh"] = np.maximum(0.0, output / cop).astype(np.float32)
        dhw_out = np.minimum(self.dhw_demand[t].astype(float), self.dhw_p * self.dhw_eff)
        dhw_use = np.maximum(0.0, dhw_out / self.dhw_eff).astype(np.float32)
        nsl = self.nsl[t].astype(np.float32)
        bat = self._battery(np.clip(np.asarray(battery, dtype=float), -1.0, 1.0) * self.bat_p * self.step_h)
        # CityLearn's float32 sum, in its order
        net = out["cooling_kwh"] + out["heating_kwh"] + dhw_use + nsl + bat + self.solar[t].astype(np.float32)
        temp = self._lstm(out["cooling"], out["heating"])
        # float32, as `read_step` gets them from CityLearn's series
        step = {"net_load_kwh": net, "indoor_temp_c": temp, "hvac_kwh": out["heating_kwh"] + out["cooling_kwh"],
                "battery_kwh": bat, "soc": self.soc,
                "pv_kwh": np.repeat(-self.solar[t].astype(np.float32)[None], self.copies, axis=0)}
        # next hour: standby losses
        self.soc = np.clip(self.soc.astype(float) * (1.0 - self.loss), self.min_soc, 1.0).astype(np.float32)
        self.t += 1
        return step

    def _battery(self, energy: np.ndarray) -> np.ndarray:
        """CityLearn's Battery.charge for every house; returns the battery's electricity (kWh, > 0 charging)."""
        cap, p = self.cap, self.bat_p
        energy_init = np.maximum(self.min_soc * cap, self.soc.astype(float) * cap)
        soc_now = energy_init / np.maximum(cap, _TINY)
        x0, x1, y0, y1 = _interp(self.cp_x, self.cp_y, soc_now)
        max_power = np.maximum(p * (y0 + (y1 - y0) * (soc_now - x0) / (x1 - x0)), 0.0)
        max_energy = max_power * self.step_h
        charging = energy >= 0
        requested_out = np.abs(energy)
        limited = np.where(charging, np.minimum(energy, max_energy), np.minimum(requested_out, max_energy))
        for _ in range(2):
            eff = self._efficiency(limited / self.step_h)
            rte = eff ** 0.5
            cap_limited = np.maximum(self.degraded - energy_init, 0.0) / np.maximum(rte, _TINY)
            dod_limited = np.maximum(energy_init - (1.0 - self.dod) * cap, 0.0) * rte
            limited = np.where(charging, np.minimum(np.minimum(energy, max_energy), cap_limited),
                               np.minimum(np.minimum(requested_out, max_energy), dod_limited))
        e = np.where(charging, limited, -limited)
        final = np.where(e >= 0, np.minimum(energy_init + e * rte, cap),
                         np.maximum(self.min_soc * cap, energy_init + e / rte))
        self.soc = (final / np.maximum(cap, _TINY)).astype(np.float32)
        delta = final - energy_init
        balance = np.where(delta >= 0, delta / rte, delta * rte).astype(np.float32)
        fade = self.fade * cap * np.abs(balance.astype(float)) / (2 * np.maximum(self.degraded, _TINY))
        self.degraded = np.maximum(self.degraded - fade, 0.0)
        return balance

    def _efficiency(self, power: np.ndarray) -> np.ndarray:
        x = np.minimum(np.maximum(np.abs(power) / np.maximum(self.bat_p, _TINY), 0.0), 1.0)
        x0, x1, y0, y1 = _interp(self.pe_x, self.pe_y, x)
        return y0 + (x - x0) * (y1 - y0) / (x1 - x0)

    def _lstm(self, cooling: np.ndarray, heating: np.ndarray) -> np.ndarray:
        """Append this hour's inputs to each house's history, run every LSTM at once, return degC."""
        t = self.t
        hist = self.history  # (E, N, F, lookback + 1), shifted one hour in place
        hist[..., :-1] = hist[..., 1:]
        hist[..., -1] = self.inputs[t]  # the temperature's slot is replaced by the prediction below
        for j, v in ((self.ix_cool, cooling), (self.ix_heat, heating)):
            hist[:, :, j, -1] = (v.astype(float) - self.lo[:, j]) / (self.hi[:, j] - self.lo[:, j])
        # The temperature input is the last `lookback` predictions, every other one the last
        # `lookback` hours up to this one (CityLearn's get_dynamics_input).
        feats = hist[..., 1:].astype(np.float32)  # (E, N, F, lookback)
        feats[:, :, self.ix_temp] = hist[:, :, self.ix_temp, :-1]
        x = torch.from_numpy(feats)
        # One torch thread, as CityLearn's own step runs (envs/threads.py): a caller's second thread
        # on a busy core made this call 10x slower.
        if self.exact:  # one copy: the block module
            # with grad on, as CityLearn calls it (under no_grad PyTorch's inference path rounds differently)
            with torch_threads(1), torch.enable_grad():
                out, (h, cell) = self.module(x.permute(0, 3, 1, 2).reshape(1, self.lookback, -1), self.state)
            self.state = (h.data, cell.data)
            last = out[:, -1]  # (1, N * hidden)
            hs = self.lstm[0].dynamics.hidden_size
            # Each house's own output layer, as its own model applies it (one batched matmul would
            # differ in the last bits); dropout is 0 in these models.
            norm = torch.cat([F.linear(last[:, k * hs:(k + 1) * hs].contiguous(), w, bias)
                              for k, (w, bias) in enumerate(self.heads)], dim=1)
        else:
            with torch_threads(1), torch.no_grad():
                out, self.state = self.houses(x.permute(1, 0, 3, 2), self.state)
            norm = out.T
        norm = norm.detach().numpy()  # (E, N)
        self.history[:, :, self.ix_temp, -1] = norm
        lo, hi = self.lo[:, self.ix_temp], self.hi[:, self.ix_temp]
        # CityLearn's norm * (hi - lo) + lo on a float32 tensor with Python floats: hi - lo in double,
        # then float32 arithmetic
        return norm * (hi - lo).astype(np.float32) + lo.astype(np.float32)
