# A tiny cooling district for tests and smoke runs: the vermont3 houses in summer, two days a
# period (vermont25_summer's first three houses).
name: vermont3_summer
dataset: vt_chittenden_county_neighborhood
comfort_band_c: [20.0, 24.0]
hvac_mode: cooling
periods:
  train: {start: "07-02", days: 2}
  test: {start: "08-01", days: 2}
buildings:
  - {id: "112208", floor_area_m2: 306.7, battery_kwh: 21.6, battery_kw: 21.6, pv_kw: 8.05}
  - {id: "147002", floor_area_m2: 202.2, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 4.84}
  - {id: "223581", floor_area_m2: 157.0, battery_kwh: 10.8, battery_kw: 10.8, pv_kw: 3.45}
