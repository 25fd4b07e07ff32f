# A tiny district for tests and smoke runs: the first three vermont25 houses, two days a period.
name: vermont3
dataset: vt_chittenden_county_neighborhood
comfort_band_c: [20.0, 24.0]
periods:
  train: {start: "01-02", days: 2}
  test: {start: "02-01", days: 2}
buildings:
  - {id: "112208", floor_area_m2: 306.7, battery_kwh: 21.6, battery_kw: 21.6, pv_kw: 8.05}
  - {id: "147002", floor_area_m2: 202.2, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 4.84}
  - {id: "223581", floor_area_m2: 157.0, battery_kwh: 10.8, battery_kw: 10.8, pv_kw: 3.45}
