# The california3 houses in summer, two days a period (tests and smoke runs).
# Device sizes: the dataset holds no floor area, only each house's PV roof area (schema.json
# `pv.autosize_attributes.roof_area`), written here as `floor_area_m2`; PV and battery come from
# coordbench's floor-area rule (docs/districts.md, "Devices sized from the floor area"); the heat
# pumps are CityLearn's autosized ones, sized over the span of the periods.
name: california3_summer
dataset: ca_alameda_county_neighborhood
comfort_band_c: [20.0, 24.0]
hvac_mode: both
heating_design_c: 3.3  # the dataset weather's 99.6 % dry-bulb (0.4 % of hours colder)
cooling_design_c: 25.6  # its 0.4 % dry-bulb
periods:
  train: {start: "07-01", days: 2}
  test: {start: "08-01", days: 2}
buildings:
  - {id: "11487", floor_area_m2: 126.7}
  - {id: "119318", floor_area_m2: 235.4}
  - {id: "122940", floor_area_m2: 126.7}
